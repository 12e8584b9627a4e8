"""Method A of Venkataraman et al. (Sect. 3.1): open-loop roll-rate parity residual."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundfdi.methods.lateral_model import P, zoh
from groundfdi.methods.parity import ParityRollRate

A_LAT = np.array([[-0.574, 1.12, -15.3, 9.78], [-3.99, -11.3, 2.5, 0.0], [0.311, -1.49, -0.944, 0.0],
                  [0.0, 1.0, 0.0683, 0.0]])
B_LAT = np.array([-0.49, -201.0, -9.61, 0.0])
D = math.pi / 180
DT = 1.0 / 92.0


def make(**kw: float) -> ParityRollRate:
    args = dict(actuator_zeta=0.77, actuator_omega=62.8, delay=0.05, position_limits=(-30 * D, 20 * D),
                rate_limit=338 * D, bessel_order=5, bessel_cutoff=2.0, threshold=12.5)
    args.update(kw)
    return ParityRollRate(A_LAT, B_LAT, DT, **args)  # type: ignore[arg-type]


def _commands(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    d_a = 0.04 * np.sin(1.1 * t) + 0.01 * rng.normal(size=n)
    d_e = -0.02 + 0.01 * np.sin(0.4 * t)
    return np.column_stack([d_e - d_a, d_e + d_a])


def test_step_equals_its_matrix_form() -> None:
    a, b = make(), make()
    cmds = _commands(500, 1)
    rng = np.random.default_rng(2)
    a.initialise(cmds[0], 0.0, 0.0, 0.0)
    b.initialise(cmds[0], 0.0, 0.0, 0.0)
    for c in cmds:
        p = rng.normal(0, 0.1)
        assert a.step(c, p) == pytest.approx(b.step_reference(c, p), abs=1e-6)  # deg/s
    np.testing.assert_allclose(a.act, b.act, atol=1e-9)


def test_residual_is_zero_on_its_own_model() -> None:
    """Feed the roll rate the model itself predicts: the residual stays at rounding level."""
    par, truth = make(), make()
    cmds = _commands(2000, 3)
    par.initialise(cmds[0], 0.0, 0.0, 0.0)
    truth.initialise(cmds[0], 0.0, 0.0, 0.0)
    worst = 0.0
    for c in cmds:
        p_true = truth.predicted_p
        truth.step(c, p_true)
        worst = max(worst, abs(par.step(c, p_true)))
    assert worst < 1e-9
    assert not par.active


def test_stuck_elevon_crosses_the_threshold() -> None:
    """Roll rate from the model with the right elevon held at −5° while it is commanded
    around −1°: |e_p| passes 12.5 °/s within a few seconds."""
    par = make()
    cmds = _commands(int(10 / DT), 4)
    ad, bd = zoh(A_LAT, B_LAT.reshape(4, 1), DT)
    x = np.zeros(4)
    par.initialise(cmds[0], 0.0, 0.0, 0.0)
    first = None
    for k, c in enumerate(cmds):
        actual_aileron = 0.5 * (-5 * D - c[0])
        x = ad @ x + bd[:, 0] * actual_aileron
        par.step(c, float(x[P]))
        if par.active and first is None:
            first = k * DT
    assert first is not None and first < 3.0


def test_actuator_limits() -> None:
    """Position limits [−30, +20]° and rate limit 338 °/s act on each elevon."""
    par = make(delay=0.0)
    par.initialise(np.zeros(2), 0.0, 0.0, 0.0)
    positions = []
    for _ in range(100):
        par.step(np.array([40 * D, -40 * D]), 0.0)
        positions.append(par.act[0].copy())
    pos = np.array(positions)
    assert pos[:, 0].max() <= 20 * D + 1e-12
    assert pos[:, 1].min() >= -30 * D - 1e-12
    assert pos[-1, 0] == pytest.approx(20 * D)
    rates = np.abs(np.diff(pos[:, 1])) / DT
    assert rates.max() <= 338 * D * 1.05  # the rate-limited command, smoothed by G_a
    # it takes about 30° / 338 °/s = 0.09 s to get there
    assert np.argmax(pos[:, 1] <= -29.9 * D) * DT > 0.08


def test_delay_fifo_has_the_delay_length() -> None:
    par = make(rate_limit=1e6)
    assert par.n_delay == 4
    par.initialise(np.zeros(2), 0.0, 0.0, 0.0)
    moved = []
    for _ in range(10):
        par.step(np.array([0.0, 0.1]), 0.0)
        moved.append(par.act[0, 1] != 0.0)
    assert moved.index(True) == 4
