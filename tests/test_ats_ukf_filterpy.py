"""The ATS-UKF's sigma-point machinery against filterpy's, an independent implementation, on the
same model and data: the time update (30)-(34) against ``MerweScaledSigmaPoints`` +
``unscented_transform``, and a whole normal-UKF step (30)-(34), (47)-(49) against filterpy's
``UnscentedKalmanFilter`` predict + update (y = x, so redrawing points as filterpy does gives the
same P_xy as the augmented set (35)). A wrong weight, a sigma point on the wrong side, a missing
Q_d or a wrong gain would each move the numbers far beyond the tolerances."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter, unscented_transform

from groundfdi.methods.airdata_model import L_STATES, noise_matrix, propagate
from groundfdi.methods.ats_ukf import MODE_UKF, AtsConfig, AtsUkf, UkfTuning


def _case(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(seed)
    x = np.array([45.0, 0.06, 0.01, 0.2, 0.05, 1.0]) + rng.normal(0, [1.0, 0.01, 0.01, 0.05, 0.02, 0.1])
    A = rng.normal(size=(L_STATES, L_STATES))
    P = A @ A.T * 1e-4 + np.diag([0.5, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4])
    u0 = np.array([0.5, 0.1, -9.6, 0.02, 0.01, 0.03]) + rng.normal(0, 0.1, 6)
    u1 = u0 + rng.normal(0, 0.2, 6)
    return x, P, u0, u1, 0.02


def _filter(x: np.ndarray, P: np.ndarray, u0: np.ndarray, tuning: UkfTuning) -> AtsUkf:
    f = AtsUkf(tuning, AtsConfig(variant="ukf"), x, P)
    f.u_prev = u0
    return f


def _points(t: UkfTuning) -> MerweScaledSigmaPoints:
    return MerweScaledSigmaPoints(L_STATES, alpha=t.alpha0, beta=t.beta0, kappa=t.kappa)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_time_update_matches_filterpy_unscented_transform(seed: int) -> None:
    x, P, u0, u1, dt = _case(seed)
    t = UkfTuning()
    ours = _filter(x, P, u0, t)
    Xp, xp, Pp = ours.time_update(u1, dt)
    pts = _points(t)
    sig = pts.sigma_points(x, P)  # (13, 6), filterpy's order: x, x + columns, x - columns
    prop = propagate(sig.T, u0, u1, dt, t.integrator).T
    G = noise_matrix(xp)
    Qd = G @ np.diag(np.asarray(t.sigma_w) ** 2) @ G.T * dt  # Q_d = G Q G^T dt of (34)
    m, C = unscented_transform(prop, pts.Wm, pts.Wc, noise_cov=Qd)
    np.testing.assert_allclose(xp, m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Pp, C, rtol=1e-9, atol=1e-15)
    # the same 13 points, ours in the order x, x - columns, x + columns
    np.testing.assert_allclose(np.sort(Xp, axis=1), np.sort(prop.T, axis=1), atol=1e-12)


@pytest.mark.parametrize("seed", [4, 5])
def test_a_normal_ukf_step_matches_filterpy_ukf(seed: int) -> None:
    x, P, u0, u1, dt = _case(seed)
    t = UkfTuning()
    ours = _filter(x, P, u0, t)
    assert ours.mode == MODE_UKF
    y = x + np.random.default_rng(seed + 100).normal(0, t.sigma_v)
    R = np.diag(np.asarray(t.sigma_v) ** 2)
    # filterpy needs Q before predict; Q_d depends on x_{k|k-1}, so take it from a dry time update
    _, xp, _ = _filter(x, P, u0, t).time_update(u1, dt)
    G = noise_matrix(xp)
    Qd = G @ np.diag(np.asarray(t.sigma_w) ** 2) @ G.T * dt
    ref = UnscentedKalmanFilter(dim_x=L_STATES, dim_z=L_STATES, dt=dt, hx=lambda s: s,
                                fx=lambda s, dt: propagate(s[:, None], u0, u1, dt, t.integrator)[:, 0],
                                points=_points(t))
    ref.x, ref.P, ref.Q, ref.R = x.copy(), P.copy(), Qd, R
    ref.predict()
    ref.update(y)
    ours.step(u1, y, dt)
    np.testing.assert_allclose(ours.x, ref.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.P, 0.5 * (ref.P + ref.P.T), rtol=1e-7, atol=1e-14)
    assert np.abs(ours.x - xp).max() > 1e-4  # the update did move the state
