"""The accelerometers' turbulence index and the thresholds fitted on it (issue 17)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundfdi.calibrate.airdata import fit_thresholds, fit_turbulence_thresholds
from groundfdi.methods.turbulence_index import TurbulenceIndex

DT = 0.02


def _index(ay: np.ndarray, az: np.ndarray) -> np.ndarray:
    ti = TurbulenceIndex(0.5, 5.0, 20.0)
    return np.array([ti.update(k * DT, float(a), float(b)) for k, (a, b) in enumerate(zip(ay, az, strict=True))])


def test_index_sees_gust_band_not_vibration_or_steady_turns():
    n = int(300 / DT)
    t = np.arange(n) * DT
    rng = np.random.default_rng(5)
    # a 0.2 Hz load-factor oscillation of 0.5 m/s^2 (gusts' band): I^2 near the filter's gain times 0.125
    gust = _index(np.zeros(n), -9.81 + 0.5 * np.sin(2 * math.pi * 0.2 * t))
    w = 2 * math.pi * 0.2
    gain = abs(1 / (1 + 1j * w * 0.5) - 1 / (1 + 1j * w * 5.0)) ** 2
    assert gust[-1] == pytest.approx(0.125 * gain, rel=0.15)
    # white vibration of 0.25 m/s^2 at 50 Hz: the fast filter takes most of it out (< a tenth)
    vib = _index(0.25 * rng.standard_normal(n), -9.81 + 0.25 * rng.standard_normal(n))
    assert vib[-1] < 0.1 * gust[-1]
    # a 30 deg banked turn held for 4 min (a steady 1.15 g): only the entry, gone a minute later
    turn = _index(np.zeros(n), np.where(t > 30.0, -9.81 / math.cos(math.radians(30)), -9.81))
    assert turn[int(60 / DT)] > turn[-1] and turn[-1] < 0.01 * turn.max()


def test_index_rate_independent():
    t50 = np.arange(0, 200, 0.02)
    t10 = np.arange(0, 200, 0.1)
    f = lambda t: -9.81 + 0.5 * np.sin(2 * math.pi * 0.15 * t)  # noqa: E731
    a = TurbulenceIndex(0.5, 5.0, 20.0)
    b = TurbulenceIndex(0.5, 5.0, 20.0)
    i50 = [a.update(float(x), 0.0, float(f(x))) for x in t50][-1]
    i10 = [b.update(float(x), 0.0, float(f(x))) for x in t10][-1]
    assert i10 == pytest.approx(i50, rel=0.1)
    with pytest.raises(ValueError):
        TurbulenceIndex(5.0, 0.5, 20.0)


def test_thresholds_that_follow_the_index_keep_calm_sensitivity():
    """Seeded C_ii whose scale grows with I^2 (calm to rough air): the fitted T_i(I^2) covers every
    sample, and its calm-air value is well below the one fixed threshold that the rough samples set."""
    rng = np.random.default_rng(11)
    n = 10_000
    I2 = rng.uniform(0.0, 1.0, n) ** 3  # most of the time calm
    scale = np.array([0.01, 1e-6, 1e-6])
    C = scale * (1.0 + 40.0 * I2)[:, None] * rng.gamma(5.0, 1 / 5.0, (n, 3))
    dC = 0.1 * C
    hours = n * 0.02 / 3600
    T, eta, k = fit_turbulence_thresholds(C, dC, I2, hours, 0.01, 10, 0.02)
    T_fixed, _ = fit_thresholds(C, dC, hours, 0.01, 10, 0.02)
    assert all(ki > 0 for ki in k)
    assert np.all(C <= np.array(T) + np.array(k) * I2[:, None])
    assert all(t < 0.3 * tf for t, tf in zip(T, T_fixed, strict=True))
    assert all(e > 0 for e in eta)
