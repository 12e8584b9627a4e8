"""Does the pitot follow the aircraft's own accelerations? A frozen reading and a pneumatic lag.

The IMU measures the specific force f; with the attitude, the inertial acceleration along the air
path is the airspeed's rate whatever the (steady) wind::

    dV/dt = a_bx cos(alpha) + a_bz sin(alpha),   a_b = f + g_b,  g_b = g (-sin theta, ., cos phi cos theta)

(body axes, no sideslip; alpha from the flight path, ``synthetic_angles.flight_path_alpha``). Its
integral v_in drifts with the accelerometer's bias, so it is compared with the pitot over a short
window only after removing a line in time from the difference. Over ``window`` bins of ``bin_s``
the residual sum of squares of the detrended difference::

    S(tau) = RSS( v_pitot - L_tau v_in  |  [1, t] )

with L_tau a first-order lag of time constant tau (L_0 = 1: a healthy pitot; tau = inf: the reading
frozen, L_inf v_in = const). Under Gaussian errors of unknown variance the generalised likelihood
ratio of "the pitot lags by tau" against "the pitot follows" is

    g = (N / 2) ln( S(0) / min_tau S(tau) )

The accelerometer's white noise (engine vibration, sigma_a) integrates into a random walk in v_in
that a healthy pitot in calm air does not follow either: its expected share of the detrended sums,
E_rw = sigma_a^2 dt bin_s tr(M C) (M the detrending projection, C_ij = min(i, j) the walk's
covariance in bins; sigma_a^2 from the sample-to-sample differences of the acceleration), is added
to every S(tau) of the denominator, so only activity beyond it counts:

    g = (N / 2) ln( S(0) / (min_tau S(tau) + E_rw) )

It needs activity: in steady flight both sums are the pitot's noise and gusts, and g <= 0; when the
aircraft speeds up, slows down, climbs or turns, a pitot that follows keeps S(0) small while S(tau)
grows, and a frozen or lagging one makes S(0) grow with the activity while S(inf) (its own noise)
or S(tau) stays small. A variance collapse of the pitot against what the IMU sees, not bit-exact
repeats. The best tau (grid argmin, refined by a parabola in ln tau) and its variance from the
curvature of (N/2) ln S are the lag estimate.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..atmosphere import G0


def airpath_acceleration(ax: float, az: float, pitch: float, roll: float, alpha: float) -> float:
    """dV/dt from the body specific forces ax, az [m/s^2], pitch, roll, alpha [rad] (no sideslip)."""
    a_bx = ax - G0 * math.sin(pitch)
    a_bz = az + G0 * math.cos(roll) * math.cos(pitch)
    return a_bx * math.cos(alpha) + a_bz * math.sin(alpha)


class Response(NamedTuple):
    g: float  # the GLR statistic (nan until the window is full)
    tau: float  # best lag [s] (inf: frozen; 0: follows; nan: not known)
    tau_var: float  # its variance from the curvature [s^2] (nan where not interior)


def detrended_rss(e: np.ndarray, t: np.ndarray) -> float:
    """Residual sum of squares of ``e`` after least squares on [1, t]."""
    tc = t - t.mean()
    ec = e - e.mean()
    stt = float(tc @ tc)
    ste = float(tc @ ec)
    return float(ec @ ec) - (ste * ste / stt if stt > 0.0 else 0.0)


class PitotResponse:
    """The statistic g over the last ``window`` bins, one bin at a time."""

    def __init__(self, bin_s: float, window: int, taus: Sequence[float]) -> None:
        if window < 4 or bin_s <= 0.0:
            raise ValueError("pitot response: window >= 4 bins and bin_s > 0")
        self.bin_s = bin_s
        self.window = window
        self.taus = tuple(sorted(float(x) for x in taus if x > 0.0)) + (math.inf,)
        self._t = np.arange(window, dtype=float) * bin_s
        idx = np.arange(1, window + 1, dtype=float)
        x = np.c_[np.ones(window), idx]
        m = np.eye(window) - x @ np.linalg.pinv(x)
        #: tr(M C): the detrended random walk's expected sum of squares per unit increment variance
        self._walk = float(np.trace(m @ np.minimum.outer(idx, idx)))
        self.reset()

    def reset(self) -> None:
        self._v_in = 0.0  # integrated inertial speed change since the start
        self._lagged = [0.0] * len(self.taus)  # L_tau v_in (the last entry, tau = inf, stays at 0)
        self._started = False
        self._bins: deque[tuple[float, ...]] = deque(maxlen=self.window)  # (pitot, v_in, L_tau v_in...)
        self._sum_p = self._sum_v = self._n = 0.0
        self._bin_dt = 0.0
        self._a_prev = math.nan
        self._diff2 = self._diff_n = 0.0  # sums of (a_k - a_(k-1))^2 / 2 and their count: sigma_a^2
        self._dt_sum = 0.0
        self.last = Response(math.nan, math.nan, math.nan)

    def update(self, dt: float, v_pitot: float, dv_dt: float) -> Response | None:
        """One sample: ``dt`` since the last one [s], the pitot's true airspeed and the air-path
        acceleration. Returns the statistic when a bin completes, else None."""
        self._v_in += dv_dt * dt
        if dt > 0.0 and self._a_prev == self._a_prev:
            d = dv_dt - self._a_prev
            self._diff2 += 0.5 * d * d
            self._diff_n += 1.0
            self._dt_sum += dt
        self._a_prev = dv_dt
        self._sum_p += v_pitot
        self._sum_v += self._v_in
        self._n += 1.0
        self._bin_dt += dt
        if self._bin_dt < self.bin_s:
            return None
        p, v = self._sum_p / self._n, self._sum_v / self._n
        self._sum_p = self._sum_v = self._n = 0.0
        self._bin_dt -= self.bin_s
        lag = self._lagged
        if not self._started:  # the lag filters start in equilibrium with the first bin
            lag[:] = [v] * (len(lag) - 1) + [0.0]
            self._started = True
        for i, tau in enumerate(self.taus[:-1]):
            lag[i] += (v - lag[i]) * min(self.bin_s / tau, 1.0)
        self._bins.append((p, v, *lag))
        if len(self._bins) < self.window:
            return None
        self.last = self._statistic()
        return self.last

    def walk_rss(self) -> float:
        """E_rw: the accelerometer noise's expected share of a detrended sum over the window."""
        if self._diff_n <= 0.0:
            return 0.0
        var_a = self._diff2 / self._diff_n
        return var_a * (self._dt_sum / self._diff_n) * self.bin_s * self._walk

    def _statistic(self) -> Response:
        b = np.asarray(self._bins)
        p, t = b[:, 0], self._t
        s0 = detrended_rss(p - b[:, 1], t)
        s = np.array([detrended_rss(p - b[:, 2 + i], t) for i in range(len(self.taus))])
        floor = 1e-9 * (s0 + float(s.max())) + 1e-12
        s0, s = max(s0, floor), np.maximum(s, floor)
        k = int(np.argmin(s))
        half_n = 0.5 * self.window
        g = half_n * math.log(s0 / (float(s[k]) + self.walk_rss()))
        tau, var = self.taus[k], math.nan
        if g <= 0.0:
            return Response(g, 0.0, math.nan)
        if 0 < k < len(self.taus) - 2:  # interior finite grid point: a parabola in ln tau
            x = np.log(np.array(self.taus[k - 1:k + 2]))
            y = half_n * np.log(s[k - 1:k + 2])
            c2, c1, _ = np.polyfit(x, y, 2)
            if c2 > 0.0:
                ln_tau = float(np.clip(-c1 / (2.0 * c2), x[0], x[2]))
                tau = math.exp(ln_tau)
                var = tau * tau / (2.0 * c2)  # 1/(d2 nll / d ln tau^2), mapped to tau
        return Response(g, tau, var)
