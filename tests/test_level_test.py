"""Level test beside the GLRT (groundfdi/methods/level_test.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import gumbel_r

from groundfdi.methods.level_test import LevelTest, envelope_law, extreme_k


def test_level_follows_the_first_order_step_response_at_irregular_intervals() -> None:
    lt = LevelTest(3, tau=10.0, k=2.0, scale0=np.ones(3), scale1=np.zeros(3))
    rng = np.random.default_rng(1)
    t = 0.0
    for dt in rng.uniform(0.01, 0.2, 400):
        lt.update(np.array([3.0, -1.0, 0.0]), float(dt))
        t += float(dt)
    expect = 1.0 - math.exp(-t / 10.0)
    assert lt.level == pytest.approx([3.0 * expect, -1.0 * expect, 0.0], rel=1e-9, abs=1e-12)
    assert lt.ready and lt.age == pytest.approx(t)


def test_thresholds_scale_with_the_turbulence_index() -> None:
    lt = LevelTest(2, tau=5.0, k=1.5, scale0=np.array([0.2, 0.1]), scale1=np.array([4.0, 2.0]))
    assert lt.thresholds(0.5) == pytest.approx([1.5 * 2.2, 1.5 * 1.1])
    assert lt.thresholds(-1.0) == pytest.approx([0.3, 0.15])  # a negative index counts as calm
    lt.update(np.array([1.0, 1.0]), 1.0)
    lt.reset()
    assert not lt.ready and lt.level == [0.0, 0.0]


def test_envelope_lies_on_or_above_every_flight() -> None:
    rng = np.random.default_rng(2)
    s = rng.uniform(0.1, 1.0, 40)
    m = 0.1 + 3.0 * s + rng.gamma(2.0, 0.1, 40)
    m0, m1 = envelope_law(m, s)
    law = m0 + m1 * s
    assert np.all(law >= m - 1e-12)
    assert np.isclose(law - m, 0.0, atol=1e-9).any()  # touches the worst flight
    assert m0 >= 0.0 and m1 > 2.0


def test_extreme_k_is_the_gumbel_quantile_with_a_floor() -> None:
    x = gumbel_r.rvs(loc=0.6, scale=0.1, size=4000, random_state=3)
    k, q = extreme_k(x, 1e-3, margin=1.0)
    assert q == pytest.approx(gumbel_r.isf(1e-3, 0.6, 0.1), rel=0.03)
    assert k == q
    k2, _ = extreme_k(x, 1e-3, margin=5.0)
    assert k2 == 5.0


def test_each_residual_can_have_its_own_time_constant() -> None:
    lt = LevelTest(2, tau=(5.0, 30.0), k=1.0, scale0=np.ones(2), scale1=np.zeros(2))
    for _ in range(250):
        lt.update(np.array([1.0, 1.0]), 0.04)  # 10 s
    assert lt.level == pytest.approx([1.0 - math.exp(-10.0 / 5.0), 1.0 - math.exp(-10.0 / 30.0)], rel=1e-9)
    assert lt.ready  # ready once the shortest has filled
