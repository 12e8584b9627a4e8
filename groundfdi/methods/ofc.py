"""Oscillatory failure case (OFC) detection and fault characterisation for the ATS-UKF.

Lu et al. (2016), Section III D 1, after Goupil (2010): an oscillatory sensor fault makes the
innovation-covariance flag F_A chatter, dropping to 0 at every zero crossing of the fault. The
OFC logic counts the crossings of the weighted fault estimate f_bar (67) through a positive and
a negative threshold in a sliding time window; one full oscillation (an excursion above +a,
one below -a and one above +a again, or the mirror) is an oscillatory failure. The combined
detection is ``D_i = max(F_A,i, OFC_i)`` (Fig. 4(b)).

``OscillationDetector`` keeps the side (+1 / -1) and time of each new excursion beyond the
thresholds; consecutive recorded excursions alternate by construction, so the number of
recorded excursions inside the window is the number of alternating threshold crossings. An
oscillation is confirmed when a new excursion is at least the ``excursions``-th within
``window_s``; the indication stays on while the estimate was beyond a threshold within the
last ``hold_s`` (which bridges the zero crossings and ends it soon after the oscillation
stops) and the last alternation is less than a window old (a fault that settles on one side
is no longer an oscillation).

``TrendFit`` classifies a flagged fault as a bias or a drift from a least-squares line through
the fault estimate since the detection (running sums, O(1) per sample).
"""

from __future__ import annotations

import math
from collections import deque


class OscillationDetector:
    """Alternating threshold-crossing counter on one fault estimate."""

    def __init__(self, threshold: float, window_s: float, excursions: int = 3, hold_s: float = 0.5) -> None:
        if threshold <= 0 or window_s <= 0 or excursions < 2 or hold_s < 0:
            raise ValueError("OFC needs threshold > 0, window_s > 0, excursions >= 2, hold_s >= 0")
        self.a = threshold
        self.window_s = window_s
        self.excursions = excursions
        self.hold_s = hold_s
        self.reset()

    def reset(self) -> None:
        self._events: deque[tuple[float, int, float]] = deque()  # (t, side, peak |value|)
        self._side = 0
        self._t_beyond = -math.inf
        self._confirmed = False
        self.active = False

    def update(self, t: float, value: float) -> bool:
        """Feed the estimate at time ``t``; returns OFC_i."""
        a = self.a
        side = 1 if value > a else (-1 if value < -a else 0)
        ev = self._events
        if side:
            self._t_beyond = t
            if side != self._side:
                ev.append((t, side, abs(value)))
                self._side = side
            elif ev:
                t0, s0, pk = ev[-1]
                if abs(value) > pk:
                    ev[-1] = (t0, s0, abs(value))
            if ev and ev[-1][0] == t:  # a new excursion: is it the n-th within the window?
                lo = t - self.window_s
                while ev and ev[0][0] < lo:
                    ev.popleft()
                self._confirmed = len(ev) >= self.excursions
        if ev and t - ev[-1][0] > self.window_s:  # no alternation for a whole window
            ev.clear()
            self._side = 0
            self._confirmed = False
        self.active = self._confirmed and t - self._t_beyond <= self.hold_s
        return self.active

    @property
    def amplitude(self) -> float:
        """Largest |estimate| of the excursions in the window (the oscillation's amplitude)."""
        return max((pk for _, _, pk in self._events), default=0.0)

    @property
    def period(self) -> float:
        """Oscillation period from the recorded excursions (two per period), NaN if < 3."""
        ev = self._events
        if len(ev) < 3:
            return math.nan
        return 2.0 * (ev[-1][0] - ev[0][0]) / (len(ev) - 1)


class TrendFit:
    """Least-squares line f = a + b (t - t0) through the samples since ``reset``."""

    def __init__(self) -> None:
        self.reset(0.0)

    def reset(self, t0: float) -> None:
        self.t0 = t0
        self.n = 0
        self.st = self.st2 = self.sf = self.sf2 = self.stf = 0.0
        self.t_last = t0

    def add(self, t: float, f: float) -> None:
        x = t - self.t0
        self.n += 1
        self.st += x
        self.st2 += x * x
        self.sf += f
        self.sf2 += f * f
        self.stf += x * f
        self.t_last = t

    def fit(self) -> tuple[float, float, float, float]:
        """(mean, slope b, std of b, value of the line at the last sample)."""
        n = self.n
        if n == 0:
            return math.nan, math.nan, math.nan, math.nan
        mt, mf = self.st / n, self.sf / n
        sxx = self.st2 - n * mt * mt
        if n < 3 or sxx <= 0:
            return mf, 0.0, math.inf, mf
        sxy = self.stf - n * mt * mf
        syy = max(self.sf2 - n * mf * mf, 0.0)
        b = sxy / sxx
        rss = max(syy - b * sxy, 0.0)
        sb = math.sqrt(rss / (n - 2) / sxx) if n > 2 else math.inf
        now = mf + b * (self.t_last - self.t0 - mt)
        return mf, b, sb, now

    def resid_var(self) -> float:
        """Residual variance about the fitted line (NaN below 3 samples)."""
        n = self.n
        if n < 3:
            return math.nan
        mt, mf = self.st / n, self.sf / n
        sxx = self.st2 - n * mt * mt
        sxy = self.stf - n * mt * mf
        syy = max(self.sf2 - n * mf * mf, 0.0)
        b = sxy / sxx if sxx > 0 else 0.0
        return max(syy - b * sxy, 0.0) / (n - 2)

    @property
    def span(self) -> float:
        return self.t_last - self.t0
