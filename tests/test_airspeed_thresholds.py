"""Weibull thresholds (43)-(44), weather law, and the reset-to-normal test (47)-(48)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from groundfdi.methods.reset_test import ResetTest, ls_slope
from groundfdi.methods.weibull_threshold import (
    RunningRMS,
    WeatherFollowingThreshold,
    exceedance,
    fit_weather_law,
    fit_weibull,
    pooled_shape,
    threshold,
)


def test_threshold_44_inverts_the_right_tail() -> None:
    for b, k, p in [(19.0, 0.6, 1e-4), (2.0, 1.3, 1e-6)]:
        assert exceedance(threshold(b, k, p), b, k) == pytest.approx(p, rel=1e-9)


def test_weibull_fit_recovers_parameters_with_covering_bounds() -> None:
    rng = np.random.default_rng(0)
    covered = 0
    for _ in range(20):
        x = stats.weibull_min.rvs(0.7, scale=3.0, size=2000, random_state=rng)
        f = fit_weibull(x)
        covered += (f.k_ci[0] <= 0.7 <= f.k_ci[1]) and (f.b_ci[0] <= 3.0 <= f.b_ci[1])
    assert covered >= 18  # 99 % bounds on each: expect ~98 % joint coverage


def test_per_flight_normalisation_pools_the_shape() -> None:
    rng = np.random.default_rng(1)
    scales = [1.0, 2.5, 6.0]
    flights = [stats.weibull_min.rvs(0.8, scale=s, size=3000, random_state=rng) for s in scales]
    fits = [fit_weibull(f) for f in flights]
    pooled = pooled_shape(flights, [f.b for f in fits])
    assert pooled.k == pytest.approx(0.8, abs=0.03)
    assert pooled.b == pytest.approx(1.0, abs=0.05)
    raw = fit_weibull(np.concatenate(flights))
    assert raw.k < 0.75  # pooling without normalisation smears the shape


def test_weather_law_fits_the_exponent_and_covers_each_flight() -> None:
    s = np.array([0.2, 0.4, 0.8, 1.6, 3.2])
    b = 5.0 * (s / 0.8) ** 0.7 * np.exp([0.05, -0.05, 0.02, 0.0, -0.02])
    b_ref, s_ref, kappa = fit_weather_law(list(b), list(s))
    assert s_ref == pytest.approx(0.8)
    assert kappa == pytest.approx(0.7, abs=0.05)
    assert np.all(b_ref * (s / s_ref) ** kappa >= b - 1e-9)
    thr = WeatherFollowingThreshold(b_ref, 0.8, 1e-4, s_ref, kappa)
    assert thr(0.4) < thr(0.8) < thr(1.6)
    assert thr(100.0) == pytest.approx(thr.base * 4.0**kappa)  # clipped


def test_running_rms_tracks_a_noise_level() -> None:
    rng = np.random.default_rng(2)
    rms = RunningRMS(tau=20.0)
    for v in 3.0 + 0.5 * rng.standard_normal(5000):
        rms.update(float(v), 0.1)
    assert rms.value == pytest.approx(0.5, rel=0.15)


def test_ls_slope_47_matches_polyfit() -> None:
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0, 5, 40))
    r = 0.3 * t - 1.0 + 0.1 * rng.standard_normal(40)
    slope, level = ls_slope(t, r)
    ref = np.polyfit(t, r, 1)
    assert slope == pytest.approx(ref[0])
    assert level == pytest.approx(np.polyval(ref, t[-1]))


def test_r4_rejects_a_zero_crossing_but_accepts_a_recovery() -> None:
    rt = ResetTest(1, 30, r_axis=np.array([1.0]), slope_axis=np.array([0.3]))
    # residual sweeping through zero at 2 m/s per second (manoeuvre)
    for k in range(30):
        t = 0.1 * k
        rt.push(t, np.array([-3.0 + 2.0 * t]))
    assert rt.update()[0] > 1.0
    # flat residual back near zero (recovered)
    for k in range(30):
        rt.push(3.0 + 0.1 * k, np.array([0.2 + 0.05 * math.sin(k)]))
    assert rt.update()[0] < 1.0
