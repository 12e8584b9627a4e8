"""The fixed-scale wind triangle's pitot bias (methods/triangle_bias.py, issue 11 item 2: a bias
present from take-off). Seeded samples of a pattern flown in a steady wind with gusts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundfdi.methods.triangle_bias import TriangleBias
from groundfdi.pipelines.airspeed import AirspeedParams
from groundfdi.pipelines.airspeed.triangle import TriangleCheck

A = 1.03  # the pitot's calibrated scale


def _pattern(seed: int, bias: float, gps_offset: tuple[float, float] = (0.0, 0.0), seconds: float = 400.0,
             turning: bool = True, hz: float = 10.0) -> list[tuple[float, float, float]]:
    """(v_pitot, ground speed, course) at ``hz``: airspeed 38-42 m/s, legs of 60 s on a square
    pattern (or one heading), wind 8 m/s from 250 deg, gusts 0.5 m/s (2 s), pitot noise 0.2 m/s."""
    rng = np.random.default_rng(seed)
    w = 8.0 * np.array([math.cos(math.radians(70.0)), math.sin(math.radians(70.0))])
    out = []
    gust = 0.0
    for i in range(int(seconds * hz)):
        t = i / hz
        heading = math.radians(90.0 * int(t // 60.0)) if turning else 0.3
        gust = gust * math.exp(-1.0 / (2.0 * hz)) + 0.5 * math.sqrt(1.0 - math.exp(-1.0 / hz)) * rng.standard_normal()
        v_air = 40.0 + 2.0 * math.sin(t / 45.0) + gust
        vg = v_air * np.array([math.cos(heading), math.sin(heading)]) + w + np.asarray(gps_offset)
        v_pitot = A * v_air + bias + 0.2 * rng.standard_normal()
        out.append((v_pitot, float(np.hypot(*vg)), math.atan2(vg[1], vg[0])))
    return out


def _solve(samples: list[tuple[float, float, float]], corr: float = 50.0):
    tri = TriangleBias()
    for v, vg, c in samples:
        tri.add(v, A, vg, c)
    return tri.solve(A, corr)


@pytest.mark.parametrize("seed", [1, 2])
def test_a_bias_from_take_off_is_measured(seed):
    """-4 m/s on the pitot from the first sample: b within 0.5 m/s of -4 and 3 sd below |b|."""
    b = _solve(_pattern(seed, -4.0))
    assert b.b == pytest.approx(-4.0, abs=0.5)
    assert abs(b.b) - 3.0 * b.sd > 2.5


@pytest.mark.parametrize("seed", [3, 4])
def test_no_bias_and_a_gps_velocity_offset_read_zero(seed):
    """A healthy pitot: |b| < 0.3 m/s; the same with a 4 m/s GPS velocity offset (it goes into the
    wind): still |b| < 0.3 m/s."""
    assert abs(_solve(_pattern(seed, 0.0)).b) < 0.3
    assert abs(_solve(_pattern(seed, 0.0, gps_offset=(2.8, -2.8))).b) < 0.3


def test_a_straight_leg_is_not_observable():
    """One heading: the wind and the bias trade off; no estimate (nan)."""
    assert math.isnan(_solve(_pattern(5, -4.0, turning=False)).b)


def test_the_check_scores_against_its_threshold():
    """TriangleCheck: z = (|b| - 3 sd) / threshold once the heading has turned; 0 uncalibrated."""
    samples = _pattern(6, -4.0)
    cal = TriangleCheck(AirspeedParams(scale0=A, triangle_threshold=1.0))
    off = TriangleCheck(AirspeedParams(scale0=A))
    for v, vg, c in samples:
        st = cal.update(0.1, v, vg, c)
        st0 = off.update(0.1, v, vg, c)
    assert st.z == pytest.approx(st.lo) and st.z > 2.5
    assert st0.z == 0.0 and st0.lo == pytest.approx(st.lo)
