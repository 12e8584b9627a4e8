"""Kinematic air-data model of Lu et al. (12)-(24), G(x) (18) and the vane model (68)-(70),
each checked against an independent computation."""

from __future__ import annotations

import numpy as np
import pytest

from groundfdi.methods.airdata_model import (
    G0,
    VaneModel,
    f_kin,
    measure,
    noise_matrix,
    propagate,
    trim_inputs,
)

RNG = np.random.default_rng(4)


def _random_states(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for _ in range(n):
        x = np.array([RNG.uniform(40, 120), RNG.uniform(-0.2, 0.3), RNG.uniform(-0.2, 0.2),
                      RNG.uniform(-0.8, 0.8), RNG.uniform(-0.5, 0.5), RNG.uniform(-3, 3)])
        u = np.array([RNG.uniform(-3, 3), RNG.uniform(-3, 3), RNG.uniform(-15, -5),
                      RNG.uniform(-0.5, 0.5), RNG.uniform(-0.3, 0.3), RNG.uniform(-0.3, 0.3)])
        out.append((x, u))
    return out


def _wind_angles(vel: np.ndarray) -> np.ndarray:
    u, v, w = vel
    V = np.linalg.norm(vel)
    return np.array([V, np.arctan2(w, u), np.arcsin(v / V)])


def _first_principles(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(12)-(17) rebuilt independently of f_kin: the body velocity V (ca cb, sb, sa cb) changes
    by the specific force plus gravity minus omega x v; its image in (V, alpha, beta) is
    differentiated numerically; Euler-angle kinematics from the rate transformation matrix."""
    V, a, b, ph, th, _ = x
    vel = V * np.array([np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b)])
    grav = G0 * np.array([-np.sin(th), np.sin(ph) * np.cos(th), np.cos(ph) * np.cos(th)])
    omega = u[3:]
    vdot = u[:3] + grav - np.cross(omega, vel)
    h = 1e-4
    wind_dot = (_wind_angles(vel + h * vdot) - _wind_angles(vel - h * vdot)) / (2 * h)
    E = np.array([[1, np.sin(ph) * np.tan(th), np.cos(ph) * np.tan(th)],
                  [0, np.cos(ph), -np.sin(ph)],
                  [0, np.sin(ph) / np.cos(th), np.cos(ph) / np.cos(th)]])
    return np.concatenate([wind_dot, E @ omega])


def test_f_matches_first_principles_body_kinematics():
    for x, u in _random_states(20):
        np.testing.assert_allclose(f_kin(x, u), _first_principles(x, u), rtol=1e-6, atol=1e-8)


def test_f_is_vectorised_over_sigma_points():
    x, u = _random_states(1)[0]
    X = x[:, None] + 0.01 * RNG.standard_normal((6, 13))
    cols = np.column_stack([f_kin(X[:, j].copy(), u) for j in range(13)])
    np.testing.assert_allclose(f_kin(X, u), cols, rtol=1e-13, atol=1e-15)


def test_G_against_numerical_jacobian():
    for x, u in _random_states(20):
        G = noise_matrix(x)
        # central differences of f in u: G = -df/du (the noise enters as u_m - w)
        num = np.empty((6, 6))
        for j in range(6):
            h = 1e-6 * max(1.0, abs(u[j]))
            e = np.zeros(6)
            e[j] = h
            num[:, j] = -(f_kin(x, u + e) - f_kin(x, u - e)) / (2 * h)
        np.testing.assert_allclose(G, num, rtol=1e-6, atol=1e-8)


def test_G_row1_erratum():
    """dV'/dw_Ay = -sin(beta), not the printed -sin(alpha)cos(beta)."""
    x = np.array([90.0, 0.2, 0.1, 0.0, 0.0, 0.0])
    G = noise_matrix(x)
    assert G[0, 1] == pytest.approx(-np.sin(0.1))
    assert abs(G[0, 1] - (-np.sin(0.2) * np.cos(0.1))) > 0.05


def test_trim_inputs_give_zero_derivatives():
    x = np.array([90.0, 0.056, 0.01, 0.2, 0.05, 1.0])
    np.testing.assert_allclose(f_kin(x, trim_inputs(x)), 0.0, atol=1e-12)


def test_heun_is_second_order_and_close_to_rk4():
    """Local error of one Heun step shrinks as dt^3 against a fine RK4 reference; at 100 Hz it is
    far below the measurement noise."""
    x, u0 = _random_states(1)[0]
    rate = np.array([3.0, -2.0, 5.0, 0.5, -0.3, 0.2])  # input slope per second

    def ref(dt: float) -> np.ndarray:
        xi = x.copy()
        m = 100
        for j in range(m):
            xi = propagate(xi, u0 + rate * dt * j / m, u0 + rate * dt * (j + 1) / m, dt / m, "rk4")
        return xi

    errs = [np.abs(propagate(x, u0, u0 + rate * dt, dt, "heun") - ref(dt)).max() for dt in (0.04, 0.02)]
    assert 6.0 < errs[0] / errs[1] < 10.0  # ~2^3
    u1 = u0 + rate * 0.01
    assert np.abs(propagate(x, u0, u1, 0.01, "heun") - ref(0.01)).max() < 1e-5
    assert np.abs(propagate(x, u0, u1, 0.01, "rk4") - ref(0.01)).max() < 1e-9
    with pytest.raises(ValueError):
        propagate(x, u0, u1, 0.01, "euler")


def test_vane_model_from_velocity_at_the_vane():
    """(69)-(70) to first order: the local flow at a vane at body position r_v = (x_v, 0, z_v)
    is v + omega x r_v; the paper's position terms are x_alpha = x_beta = -x_v, z_beta = -z_v."""
    V, a, b = 90.0, 0.06, 0.02
    p, q, r = 0.05, 0.03, -0.04
    xv, zv = 7.0, 0.3
    vel = V * np.array([np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b)])
    loc = vel + np.cross([p, q, r], [xv, 0.0, zv])
    a_v = np.arctan2(loc[2], loc[0])
    b_v = np.arcsin(loc[1] / np.linalg.norm(loc))
    vane = VaneModel(x_alpha=-xv, x_beta=-xv, z_beta=-zv)
    x = np.array([V, a, b, 0.0, 0.0, 0.0])
    y = measure(x, np.array([0, 0, 0, p, q, r], float), vane)
    assert y[1] == pytest.approx(a_v, abs=2e-5)
    assert y[2] == pytest.approx(b_v, abs=2e-5)
    # offsets and wash factors, and the simple model is the identity
    vane2 = VaneModel(c_alpha0=0.01, c_up=0.1, c_beta0=-0.02, c_si=0.05)
    y2 = measure(x, np.zeros(6), vane2)
    assert y2[1] == pytest.approx(0.01 + 1.1 * a)
    assert y2[2] == pytest.approx(-0.02 + 1.05 * b)
    assert measure(x, np.zeros(6)) is x


def test_wing_tip_vane_sees_the_roll_rate():
    """A vane off the symmetry plane, r_v = (x_v, y_v, 0) (a wing-tip boom): the local flow
    v + omega x r_v gives alpha + (p y_v - q x_v) / V to first order; y_alpha = -y_v."""
    V, a, b = 45.0, 0.05, 0.0
    p, q, r = 0.4, 0.02, 0.03
    xv, yv = 0.6, 4.6
    vel = V * np.array([np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b)])
    loc = vel + np.cross([p, q, r], [xv, yv, 0.0])
    a_v = np.arctan2(loc[2], loc[0])
    x = np.array([V, a, b, 0.0, 0.0, 0.0])
    u = np.array([0, 0, 0, p, q, r], float)
    y = measure(x, u, VaneModel(x_alpha=-xv, y_alpha=-yv))
    assert y[1] == pytest.approx(a_v, abs=2e-4)
    # 2.3 deg of roll-rate position error that the nose-boom model (y_alpha = 0) leaves in the innovation
    assert abs(measure(x, u, VaneModel(x_alpha=-xv))[1] - a_v) > 0.03
