"""``TriangleCheck``: the pitot's bias against the GPS wind triangle with the scale fixed
(methods/triangle_bias.py), over the whole flight.

A bias present from take-off is learnt by the wind EKF's scale and the observer's Theta_uu from
the first sample, so R1 and R2 see only what is left. The triangle with the scale held at the
calibrated scale0 and its constant free does not learn it: ``z = (|b| - k sd) / threshold``
(>= 1: the pitot's signature).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ...methods.triangle_bias import TriangleBias
from .params import AirspeedParams

#: the triangle is solved once per this many seconds of samples (a solve costs two 3x3 solves)
SOLVE_EVERY_S = 1.0


class TriangleState(NamedTuple):
    z: float  # (|b| - k sd) / threshold, 0 while not observable or not calibrated
    b: float  # the bias [m/s] (nan: not observable)
    sd: float  # its standard deviation [m/s]
    lo: float  # |b| - k sd [m/s] (nan: not observable)


OFF = TriangleState(0.0, math.nan, math.nan, math.nan)


class TriangleCheck:
    def __init__(self, p: AirspeedParams) -> None:
        self.p = p
        self.on = p.triangle_check
        self.tri = TriangleBias()
        self.state = OFF
        self._since_solve = 0.0
        self._dt_sum = 0.0
        self._n = 0

    def reset(self) -> None:
        """A new flight."""
        self.tri.reset()
        self.state = OFF
        self._since_solve = self._dt_sum = 0.0
        self._n = 0

    def update(self, dt: float, v_pitot: float, vg: float, course: float) -> TriangleState:
        if not self.on:
            return OFF
        p = self.p
        self.tri.add(v_pitot, p.scale0, vg, course)
        self._since_solve += dt
        self._dt_sum += dt
        self._n += 1
        if self._since_solve < SOLVE_EVERY_S:
            return self.state
        self._since_solve = 0.0
        corr = p.triangle_corr_s * self._n / self._dt_sum if self._dt_sum > 0.0 else 1.0
        b = self.tri.solve(p.scale0, corr)
        if not b.b == b.b:
            return self.state
        lo = abs(b.b) - p.triangle_sigmas * b.sd
        thr = p.triangle_threshold
        z = max(lo, 0.0) / thr if thr > 0.0 and math.isfinite(thr) else 0.0
        self.state = TriangleState(z, b.b, b.sd, lo)
        return self.state
