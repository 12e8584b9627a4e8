"""A pitot bias against the GPS wind triangle, without the pitot's calibration drifting with it.

The wind EKF's scale a_hat and the observer's Theta_uu learn a pitot bias present from take-off
(there is no "before" to compare with). The squared wind triangle with the scale fixed at the
profile's a (``wind_ekf.WindTriangleLS``), with its constant left free::

    -2 v_gn w_n - 2 v_ge w_e + c = (v_pitot / a)^2 - v_g^2

is exact with c = |w|^2 for a pitot that reads a |v_g - w|. A bias b on the pitot, v_pitot =
a V + b, adds (V + b/a)^2 - V^2 ~ 2 V b / a to the right side at airspeed V, which the free constant
takes up: delta = c - |w|^2 ~ 2 V b / a, so b_hat = a delta / (2 V_mean), V_mean the mean of
v_pitot / a (the airspeed varies little across a pattern's legs).
Its standard deviation follows from the least-squares covariance of (w_n, w_e, c), the residual
variance inflated by ``corr_samples`` (gusts correlate the samples), through the gradient
(-2 w_n, -2 w_e, 1) of delta. A GPS velocity offset (a constant vector) is taken up by w, a
propulsion fault does not reach it: it implicates the pitot only. Observable once the heading has
turned (the same spread rule as the wind's start).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .wind_ekf import WindTriangleLS


class Bias(NamedTuple):
    b: float  # pitot bias [m/s] (nan: not observable yet)
    sd: float  # its standard deviation [m/s]


NONE = Bias(math.nan, math.nan)


class TriangleBias:
    """Accumulates the triangle over a flight; ``solve`` gives the bias and its deviation."""

    def __init__(self, min_spread: float = 0.3) -> None:
        self.min_spread = min_spread
        self.reset()

    def reset(self) -> None:
        self.ls = WindTriangleLS()
        self._v_sum = 0.0

    def add(self, v_pitot: float, a: float, v_g: float, psi_g: float) -> None:
        self.ls.add(v_pitot, a, v_g, psi_g)
        self._v_sum += v_pitot / a

    def solve(self, a: float, corr_samples: float) -> Bias:
        ls = self.ls
        n = ls.n
        if n < 10:
            return NONE
        m = ls.ata[:2, :2]
        tr = float(m[0, 0] + m[1, 1])
        if tr <= 0.0 or float(np.linalg.eigvalsh(m)[0]) / tr < self.min_spread:
            return NONE
        try:
            x = np.linalg.solve(ls.ata, ls.atb)
            grad = np.array([-2.0 * x[0], -2.0 * x[1], 1.0])
            q = float(grad @ np.linalg.solve(ls.ata, grad))
        except np.linalg.LinAlgError:
            return NONE
        v_mean = self._v_sum / n
        delta = float(x[2] - x[0] * x[0] - x[1] * x[1])
        rss = max(ls.btb - float(x @ ls.atb), 0.0)
        var = rss / max(n - 3, 1) * max(corr_samples, 1.0) * q
        k = a / (2.0 * max(v_mean, 1.0))
        return Bias(k * delta, k * math.sqrt(max(var, 0.0)))
