"""Oscillatory-failure detection and the bias/drift line fit (groundfdi.methods.ofc)."""

from __future__ import annotations

import numpy as np
import pytest

from groundfdi.methods.ofc import OscillationDetector, TrendFit


def _feed(det: OscillationDetector, t: np.ndarray, f: np.ndarray) -> np.ndarray:
    return np.array([det.update(float(a), float(b)) for a, b in zip(t, f, strict=True)])


def test_one_full_oscillation_is_detected_and_ends_with_it():
    t = np.arange(0, 14, 0.01)
    A = 0.035
    f = np.where((t >= 2) & (t < 10), -A * np.sin(np.pi * (t - 2)), 0.0)
    det = OscillationDetector(0.0087, 3.0, 3, 0.5)
    on = _feed(det, t, f)
    first = t[on.argmax()]
    # excursions start where |sin| = a/A, i.e. 0.08 s after each zero crossing: the third one
    # (one full period) at 2 + 2.08 s
    assert first == pytest.approx(4.08, abs=0.03)
    assert on[(t > 4.2) & (t < 10)].all()  # bridges every zero crossing
    assert not on[t > 10.45].any()  # hold 0.5 s after the last excursion (|f| > a until 9.92 s)
    assert det.period != det.period  # window emptied: no period
    det2 = OscillationDetector(0.0087, 3.0, 3, 0.5)
    _feed(det2, t[t < 8], f[t < 8])
    assert det2.amplitude == pytest.approx(A, rel=0.01)
    assert det2.period == pytest.approx(2.0, abs=0.05)


def test_bias_drift_and_noise_are_not_oscillations():
    rng = np.random.default_rng(3)
    t = np.arange(0, 20, 0.01)
    det = OscillationDetector(0.0087, 3.0, 3, 0.5)
    assert not _feed(det, t, 0.03 + 0.002 * rng.standard_normal(t.size)).any()
    det.reset()
    assert not _feed(det, t, 0.01 * t).any()
    det.reset()
    assert not _feed(det, t, 0.003 * rng.standard_normal(t.size)).any()  # inside the band
    det.reset()
    # a slow oscillation (period 10 s) has no 3 alternations within 3 s
    assert not _feed(det, t, 0.035 * np.sin(2 * np.pi * t / 10)).any()
    with pytest.raises(ValueError):
        OscillationDetector(0.0, 3.0)


def test_trend_fit_slope_and_its_uncertainty():
    rng = np.random.default_rng(4)
    tf = TrendFit()
    tf.reset(30.0)
    t = np.arange(30.0, 32.0, 0.01)
    f = 0.01 * (t - 29.0) + 0.0018 * rng.standard_normal(t.size)
    for a, b in zip(t, f, strict=True):
        tf.add(float(a), float(b))
    mean, b, sb, now = tf.fit()
    assert b == pytest.approx(0.01, abs=4 * sb)
    # sigma_b = sigma sqrt(12 / n) / span for n evenly spaced samples
    assert sb == pytest.approx(0.0018 * np.sqrt(12 / t.size) / 2.0, rel=0.15)
    assert now == pytest.approx(0.01 * (t[-1] - 29.0), abs=0.002)
    assert mean == pytest.approx(f.mean())
    tf.reset(0.0)
    assert np.isnan(tf.fit()[0])
