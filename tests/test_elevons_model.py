"""Lateral design models of Venkataraman et al. (16)/(17), the delay chain (10), the
stuck models (11), the actuator G_a, checked against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import lti, step

from groundfdi.methods.lateral_model import (
    LEFT,
    PHI,
    RIGHT,
    Actuator,
    LateralModel,
    R,
    delay_steps,
    design_model,
    zoh,
)

A_LAT = [[-0.574, 1.12, -15.3, 9.78], [-3.99, -11.3, 2.5, 0.0], [0.311, -1.49, -0.944, 0.0],
         [0.0, 1.0, 0.0683, 0.0]]
B_LAT = [-0.49, -201.0, -9.61, 0.0]


@pytest.fixture
def model() -> LateralModel:
    return LateralModel.from_aileron(A_LAT, B_LAT)


def test_b_lat2_is_the_papers_17(model: LateralModel) -> None:
    printed = np.array([[0.245, -0.245], [100.5, -100.5], [4.805, -4.805], [0.0, 0.0]])
    np.testing.assert_allclose(model.b, printed, atol=1e-12)


@pytest.mark.parametrize(("hz", "n"), [(92.0, 4), (46.0, 2), (100.0, 5), (10.0, 0)])
def test_delay_states_follow_the_rate(hz: float, n: int) -> None:
    assert delay_steps(0.05, 1.0 / hz) == n


def test_zoh_matches_an_ode_integration(model: LateralModel) -> None:
    dt = 1.0 / 92.0
    ad, bd = model.discrete(dt)
    x0 = np.array([0.3, -0.2, 0.1, 0.05])
    u = np.array([0.02, -0.03])
    sol = solve_ivp(lambda _t, x: model.a @ x + model.b @ u, (0.0, dt), x0, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(ad @ x0 + bd @ u, sol.y[:, -1], rtol=1e-8, atol=1e-11)


def test_nominal_chain_delays_r_and_phi_by_n_samples(model: LateralModel) -> None:
    dt = 1.0 / 92.0
    m = design_model(model, dt, 4, None)
    assert m.n == 12  # 4 plant + 4 x 2 delay states (Sect. 3.3.1)
    ad, bd = model.discrete(dt)
    rng = np.random.default_rng(1)
    x = np.zeros(m.n)
    plant = np.zeros(4)
    history = []
    for _ in range(40):
        u = rng.normal(0, 0.05, 2)
        x = m.a @ x + m.b @ u
        plant = ad @ plant + bd @ u
        history.append(plant[[R, PHI]].copy())
        if len(history) > 4:
            np.testing.assert_allclose(m.c @ x, history[-5], atol=1e-12)


def test_augmented_models_are_observable(model: LateralModel) -> None:
    """Sect. 3.3.1: '(A_a, B_a, C_a) is also observable'; the stuck models too."""
    for stuck in (None, LEFT, RIGHT):
        m = design_model(model, 1.0 / 92.0, 4, stuck)
        obs = np.vstack([m.c @ np.linalg.matrix_power(m.a, k) for k in range(m.n)])
        assert np.linalg.matrix_rank(obs) == m.n


@pytest.mark.parametrize("stuck", [LEFT, RIGHT])
def test_stuck_model_is_the_nominal_with_that_elevon_held(model: LateralModel, stuck: int) -> None:
    """(11): the stuck model with u(l) = s equals the nominal model driven by δ_l = s,
    whatever δ_l is commanded."""
    dt = 1.0 / 92.0
    nom = design_model(model, dt, 4, None)
    stk = design_model(model, dt, 4, stuck)
    assert stk.n == 13
    s = math.radians(-5.0)
    rng = np.random.default_rng(2)
    xn = np.zeros(nom.n)
    xs = np.zeros(stk.n)
    xs[-1] = s
    for _ in range(50):
        cmd = rng.normal(0, 0.1, 2)
        held = cmd.copy()
        held[stuck] = s
        xn = nom.a @ xn + nom.b @ held
        xs = stk.a @ xs + stk.b @ cmd
        np.testing.assert_allclose(stk.c @ xs, nom.c @ xn, atol=1e-12)
    assert xs[-1] == s


def test_actuator_step_response_is_the_second_order_g_a() -> None:
    dt = 1.0 / 92.0
    act = Actuator(0.77, 62.8, dt, channels=1)
    y = np.array([act.step(np.array([1.0]))[0] for _ in range(60)])
    _, y_ref = step(lti([62.8**2], [1.0, 2 * 0.77 * 62.8, 62.8**2]), T=dt * np.arange(0, 61))
    np.testing.assert_allclose(y, y_ref[1:], atol=1e-9)  # output after each held sample
    assert y.max() == pytest.approx(1.0 + math.exp(-math.pi * 0.77 / math.sqrt(1 - 0.77**2)), abs=2e-3)
    assert y[-1] == pytest.approx(1.0, abs=1e-6)


def test_zoh_of_a_scalar_system() -> None:
    ad, bd = zoh(np.array([[-2.0]]), np.array([[4.0]]), 0.1)
    assert ad[0, 0] == pytest.approx(math.exp(-0.2))
    assert bd[0, 0] == pytest.approx(2.0 * (1 - math.exp(-0.2)))
