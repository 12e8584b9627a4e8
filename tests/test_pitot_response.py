"""The response test: a pitot that does not follow the aircraft's own accelerations (issue 11 item 2).

Seeded synthetic speed histories: the true airspeed changes as a pattern's legs change speed
(accelerations of 0.2-0.5 m/s^2), the IMU's air-path acceleration carries a bias and vibration,
the pitot white noise and gusts the IMU does not see.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundfdi.calibrate import serial_map
from groundfdi.calibrate.airspeed_pitot_only import response_threshold
from groundfdi.methods.pitot_response import PitotResponse, airpath_acceleration, detrended_rss
from groundfdi.pipelines.airspeed import AirspeedParams
from groundfdi.pipelines.airspeed.checks import LevelState
from groundfdi.pipelines.airspeed.isolation import Signatures, hypotheses, pitot_only_misfit

HZ = 10.0
TAUS = (5.0, 10.0, 20.0, 40.0)


def _flight(seed: int, seconds: float = 300.0,
            active: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(airspeed, gusts on it, IMU air-path acceleration, pitot noise) at HZ: speed changes of 4-6 m/s
    every 30-40 s (or none), accelerometer bias 0.06 m/s^2 and 0.25 m/s^2 vibration, pitot noise
    0.15 m/s and gusts of 0.3 m/s (1 s correlation) the IMU does not see."""
    rng = np.random.default_rng(seed)
    n = int(seconds * HZ)
    target = np.full(n, 40.0)
    if active:  # a leg every 30-40 s, each 4-6 m/s faster or slower than the last
        t, sign = 30.0, 1.0
        while t < seconds:
            target[int(t * HZ):] = 40.0 + sign * rng.uniform(2.0, 3.0)
            t += rng.uniform(30.0, 40.0)
            sign = -sign
    v = np.empty(n)
    a = np.empty(n)
    x = 40.0
    for i in range(n):  # the autopilot's first-order speed response, at most 0.5 m/s^2
        acc = float(np.clip((target[i] - x) / 8.0, -0.5, 0.5))
        x += acc / HZ
        v[i], a[i] = x, acc
    gust = np.zeros(n)
    e = rng.standard_normal(n)
    for i in range(1, n):
        gust[i] = gust[i - 1] * math.exp(-1.0 / HZ) + 0.3 * math.sqrt(1.0 - math.exp(-2.0 / HZ)) * e[i]
    a_imu = a + 0.06 + 0.25 * rng.standard_normal(n)
    return v, gust, a_imu, 0.15 * rng.standard_normal(n)


def _lagged(v: np.ndarray, tau: float) -> np.ndarray:
    out = np.empty_like(v)
    s = v[0]
    for i, x in enumerate(v):
        s += (x - s) / (tau * HZ)
        out[i] = s
    return out


def _run(pitot: np.ndarray, a_imu: np.ndarray, start: float = 0.0) -> list[tuple[float, float, float, float]]:
    """(time, g, tau, tau variance) at every completed bin from ``start`` s on."""
    test = PitotResponse(1.0, 30, TAUS)
    out = []
    for i, (p, a) in enumerate(zip(pitot, a_imu, strict=True)):
        r = test.update(1.0 / HZ, float(p), float(a))
        if r is not None and i / HZ >= start:
            out.append((i / HZ, r.g, r.tau, r.tau_var))
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_pitot_that_follows_stays_low_a_frozen_one_does_not(seed):
    """Healthy: g below 15 everywhere (fault-free lightplane flights reach 21-28, the threshold is
    1.5 x the calibration flights' largest); frozen at 100 s with its noise still on it: g above 40
    within 80 s, tau = inf (frozen)."""
    v, gust, a, noise = _flight(seed)
    healthy = _run(v + gust + noise, a)
    assert max(g for _, g, _, _ in healthy) < 15.0
    frozen = v + gust
    frozen[int(100 * HZ):] = frozen[int(100 * HZ)]
    out = _run(frozen + noise, a, start=100.0)
    hit = [(t, tau) for t, g, tau, _ in out if g > 40.0]
    assert hit and hit[0][0] <= 180.0
    assert math.isinf(hit[0][1])


@pytest.mark.parametrize("seed", [4, 5])
def test_a_lag_of_20_s_is_found_and_estimated(seed):
    """A first-order pitot lag of 20 s from 60 s: g above 40 where the speed has changed, and the
    estimated tau within 12-32 s there, with a finite variance."""
    v, gust, a, noise = _flight(seed)
    p = v + gust
    p[int(60 * HZ):] = _lagged(p[int(60 * HZ):], 20.0)
    out = [r for r in _run(p + noise, a, start=100.0) if r[1] > 40.0]
    assert out
    taus = [tau for _, _, tau, _ in out if math.isfinite(tau)]
    assert len(taus) >= 0.8 * len(out)
    assert 12.0 <= float(np.median(taus)) <= 32.0
    assert any(math.isfinite(var) and var > 0.0 for _, _, _, var in out)


def test_no_activity_no_detection():
    """In steady flight a frozen reading is not detectable by this test (nothing for the pitot to
    follow): g stays low. The reason is stated in docs/airspeed.md."""
    v, _, a, noise = _flight(6, active=False)
    frozen = np.full_like(v, v[0])
    assert max(g for _, g, _, _ in _run(frozen + noise, a)) < 15.0


def test_detrended_rss_removes_a_line():
    t = np.arange(30.0)
    rng = np.random.default_rng(0)
    e = rng.standard_normal(30)
    assert detrended_rss(3.0 + 0.2 * t + e, t) == pytest.approx(detrended_rss(e, t))
    assert detrended_rss(3.0 + 0.2 * t, t) == pytest.approx(0.0, abs=1e-9)


def test_airpath_acceleration_level_turn_and_climb():
    """Steady level flight at pitch = alpha: zero; a steady climb (pitch = gamma + alpha, the specific
    force balancing gravity along the body): zero; a 0.5 m/s^2 acceleration along the body: 0.5."""
    g0 = 9.80665
    al = math.radians(4.0)
    ax, az = g0 * math.sin(al), -g0 * math.cos(al)
    assert airpath_acceleration(ax, az, al, 0.0, al) == pytest.approx(0.0, abs=1e-9)
    th = math.radians(10.0)
    ax, az = g0 * math.sin(th), -g0 * math.cos(th)
    assert airpath_acceleration(ax, az, th, 0.0, 0.0) == pytest.approx(0.0, abs=1e-9)
    assert airpath_acceleration(0.5, -g0, 0.0, 0.0, 0.0) == pytest.approx(0.5)


def test_response_implicates_the_pitot_only():
    """All levels at zero and the response test at 1.5 x its threshold: the pitot fits, propulsion
    and GPS misfit by (1.5 / 0.5)^2 = 9, more than the margin."""
    p = AirspeedParams()
    lv = LevelState((0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0, 0.0], [1.0, 0.5, 1.0, 0.2], False, False, True)
    miss = pitot_only_misfit(p, 1.5, math.nan, math.nan)
    assert miss == pytest.approx(9.0)
    fits = hypotheses(p, lv, Signatures(0.3, 0.1, True, True, 1.5, miss), 0)
    assert fits["airspeed_sensor"].chi2 == pytest.approx(0.0)
    for k in ("propulsion", "gps"):
        assert fits[k].chi2 - fits["airspeed_sensor"].chi2 == pytest.approx(9.0)
        assert fits[k].chi2 > p.isolation_margin
    quiet = hypotheses(p, lv, Signatures(0.3, 0.1, True, True, 0.0, 0.0), 0)
    assert quiet["propulsion"].chi2 == pytest.approx(0.0)


def test_triangle_misfit_counts_its_deviation_beyond_the_scale_spread():
    """Threshold 1.87 m/s (fault-free spread 1.87 / 1.5 = 1.247 m/s): b = -2.8 +- 0.76 m/s misfits by
    (2.8 - 1.247)^2 / (0.76^2 + (0.5 x 1.247)^2); -1.2 +- 0.07 (within the spread): 0; uncalibrated
    (threshold 0) or not observable (nan): 0."""
    p = AirspeedParams(triangle_threshold=1.87)
    spread = 1.87 / 1.5
    want = (2.8 - spread) ** 2 / (0.76**2 + (0.5 * spread) ** 2)
    assert pitot_only_misfit(p, 0.0, -2.8, 0.76) == pytest.approx(want)
    assert pitot_only_misfit(p, 0.0, -1.2, 0.07) == 0.0
    assert pitot_only_misfit(AirspeedParams(), 0.0, -2.8, 0.76) == 0.0
    assert pitot_only_misfit(p, 0.0, math.nan, math.nan) == 0.0


def test_calibrated_threshold_is_the_margin_times_the_largest():
    """calibrate: 1.5 x the largest armed g of the fault-free flights; disarmed and nan samples
    ignored; no IMU anywhere: 0 (off)."""
    def flight(g: list[float], armed: list[float]) -> tuple[dict[str, np.ndarray], list[float], list[float]]:
        return {"response_g": np.array(g), "armed": np.array(armed)}, [], []

    kept = [flight([3.0, 12.0, math.nan], [1, 1, 1]), flight([50.0, 20.0], [0, 1])]
    thr, line = response_threshold(serial_map, kept, AirspeedParams())
    assert thr == pytest.approx(30.0)
    assert "20.00" in line
    thr, _ = response_threshold(serial_map, [flight([math.nan], [1])], AirspeedParams())
    assert thr == 0.0
