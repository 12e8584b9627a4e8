"""GPS velocity against GPS position: is the ground velocity that R1 uses self-consistent?

Not in Hansen & Blanke. R1 compares the pitot with GPS-plus-wind, so a GPS velocity fault and a
pitot fault both move it; Table II tells them apart through the thrust model (R2), which in
turbulence, or on a new airframe, can be too uncertain to speak. A receiver's position and
velocity are separate solutions (pseudorange and Doppler), so over a window W

    e_gps = | (p(t) - p(t - W)) - integral_{t-W}^{t} v dt | / W          [m/s]

(p the horizontal position in a local north-east frame, v = (v_g cos chi, v_g sin chi) from
groundspeed and course, integrated by the trapezoid rule between fixes, position and velocity
of the same fix) stays at the position noise's share (a few tenths of a m/s) whatever the
aircraft does, and a velocity bias b appears in full: e_gps ~ |b|.
"""

from __future__ import annotations

import math
from collections import deque

EARTH_RADIUS = 6_371_000.0  # m, spherical: W of flight spans a few hundred metres


class GpsConsistency:
    """Windowed position-against-integrated-velocity check of one GPS source."""

    def __init__(self, window_s: float, max_gap_s: float = 2.0) -> None:
        self.window_s = window_s
        self.max_gap_s = max_gap_s
        self._ref: tuple[float, float] | None = None  # lat0, cos(lat0) [rad]
        self._fixes: deque[tuple[float, float, float, float, float]] = deque()  # t, N, E, int vN, int vE
        self._last: tuple[float, float, float] | None = None  # t, vN, vE of the previous fix
        self.value = math.nan  # e_gps of the latest full window [m/s]

    def reset(self) -> None:
        self._fixes.clear()
        self._last = None
        self.value = math.nan

    def update(self, t: float, lat_deg: float, lon_deg: float, v_g: float, course: float) -> float:
        """Add one fix (its time, position and velocity); returns e_gps (nan until a window is full)."""
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        if self._ref is None:
            self._ref = (lat, math.cos(lat))
        lat0, c0 = self._ref
        north = (lat - lat0) * EARTH_RADIUS
        east = (lon * c0) * EARTH_RADIUS
        vn, ve = v_g * math.cos(course), v_g * math.sin(course)
        last = self._last
        if last is not None and not (0.0 < t - last[0] <= self.max_gap_s):
            self.reset()  # a gap or time going back: start the window again
            last = None
        if last is None:
            i_n = i_e = 0.0
        else:
            dt = t - last[0]
            _, _, _, i_n0, i_e0 = self._fixes[-1]
            i_n = i_n0 + 0.5 * (vn + last[1]) * dt
            i_e = i_e0 + 0.5 * (ve + last[2]) * dt
        self._fixes.append((t, north, east, i_n, i_e))
        self._last = (t, vn, ve)
        fixes = self._fixes
        while len(fixes) > 2 and fixes[1][0] <= t - self.window_s:
            fixes.popleft()
        t0, n0, e0, in0, ie0 = fixes[0]
        span = t - t0
        if span >= self.window_s * 0.999:
            self.value = math.hypot((north - n0) - (i_n - in0), (east - e0) - (i_e - ie0)) / span
        return self.value
