"""A turbulence index from the accelerometers, for thresholds that follow the weather (issue 17).

An air-data sensor fault does not move the specific force, gusts do: a vertical gust changes the
angle of attack and so the lift (A_z), a lateral one the sideslip and so the side force (A_y).
The index is the mean square of A_y and A_z band-passed between the engine-vibration band and
the manoeuvres, the difference of two first-order low-pass filters with time constants
``tau_fast`` (vibration out) and ``tau_slow`` (turns and pull-ups out, they are steady load
factors), averaged by a third first-order filter over ``tau_mean`` (the weather now, not one
gust):

    I^2 = LP_mean[ (LP_fast(A) - LP_slow(A))_y^2 + (LP_fast(A) - LP_slow(A))_z^2 ]   [m^2/s^4]

Each filter is the exact discretisation of dx/dt = (u - x)/tau over the actual sample interval,
so the index does not depend on the telemetry rate. It starts at the first sample's value
(band-pass 0, so I^2 grows from 0 over ``tau_mean``).
"""

from __future__ import annotations

import math


class TurbulenceIndex:
    """Band-passed mean square specific force (module docstring)."""

    def __init__(self, tau_fast: float, tau_slow: float, tau_mean: float) -> None:
        if not 0 < tau_fast < tau_slow or tau_mean <= 0:
            raise ValueError("TurbulenceIndex needs 0 < tau_fast < tau_slow and tau_mean > 0")
        self.tau = (tau_fast, tau_slow, tau_mean)
        self.reset()

    def reset(self) -> None:
        self._t = math.nan
        self._fast = [0.0, 0.0]
        self._slow = [0.0, 0.0]
        self.i2 = 0.0

    def update(self, t: float, ay: float, az: float) -> float:
        """Add the sample at ``t``; returns I^2."""
        if self._t != self._t:
            self._t = t
            self._fast = [ay, az]
            self._slow = [ay, az]
            return self.i2
        dt = t - self._t
        if dt <= 0:
            return self.i2
        self._t = t
        tf, ts, tm = self.tau
        kf, ks, km = (1.0 - math.exp(-dt / tf), 1.0 - math.exp(-dt / ts), 1.0 - math.exp(-dt / tm))
        bp2 = 0.0
        for j, a in enumerate((ay, az)):
            self._fast[j] += kf * (a - self._fast[j])
            self._slow[j] += ks * (a - self._slow[j])
            d = self._fast[j] - self._slow[j]
            bp2 += d * d
        self.i2 += km * (bp2 - self.i2)
        return self.i2
