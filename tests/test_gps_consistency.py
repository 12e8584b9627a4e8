"""GPS position against integrated GPS velocity (groundfdi/methods/gps_consistency.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundfdi.methods.gps_consistency import EARTH_RADIUS, GpsConsistency


def _circle(t: np.ndarray, v: float = 40.0, omega: float = 0.15, lat0: float = 55.8, lon0: float = 12.5):
    """A constant-speed turn: position (lat, lon in deg), ground speed and course along it."""
    chi = omega * t
    north = v / omega * np.sin(chi)
    east = v / omega * (1.0 - np.cos(chi))
    lat = lat0 + np.degrees(north / EARTH_RADIUS)
    lon = lon0 + np.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
    return lat, lon, np.full(t.shape, v), chi % (2 * math.pi)


def test_consistent_fixes_in_a_turn_give_a_small_value() -> None:
    t = np.arange(0.0, 60.0, 0.2)
    lat, lon, vg, chi = _circle(t)
    chk = GpsConsistency(10.0)
    out = [chk.update(*a) for a in zip(t, lat, lon, vg, chi, strict=True)]
    assert math.isnan(out[10])  # window not yet full
    assert np.nanmax(out) < 0.05  # trapezoid over 0.2 s in a 0.15 rad/s turn


def test_a_velocity_bias_appears_in_full() -> None:
    t = np.arange(0.0, 60.0, 0.2)
    lat, lon, vg, chi = _circle(t)
    chk = GpsConsistency(10.0)
    out = [chk.update(ti, la, lo, v + (6.0 if ti >= 30.0 else 0.0), c)
           for ti, la, lo, v, c in zip(t, lat, lon, vg, chi, strict=True)]
    # a bias along the course turns with it: over W the integral is the chord, not the arc
    chord = 2.0 * math.sin(0.15 * 10.0 / 2.0) / (0.15 * 10.0)
    assert out[-1] == pytest.approx(6.0 * chord, rel=0.01)
    assert np.nanmax(out[:140]) < 0.05  # before the bias


def test_a_gap_restarts_the_window() -> None:
    chk = GpsConsistency(5.0)
    for k in range(40):
        chk.update(0.2 * k, 55.0, 12.0, 0.0, 0.0)
    assert chk.value == pytest.approx(0.0, abs=1e-9)
    chk.update(20.0, 55.0, 12.0, 0.0, 0.0)  # 12 s later
    assert math.isnan(chk.value)
