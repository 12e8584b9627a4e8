"""UKF / RTS-UKF / ATS-UKF of Lu et al. Section III on the kinematic air-data model."""

from __future__ import annotations

import numpy as np
import pytest

from groundfdi.methods.airdata_model import VaneModel, trim_inputs
from groundfdi.methods.ats_ukf import MODE_INIT, MODE_RTS, MODE_UKF, AtsConfig, AtsUkf, UkfTuning
from groundfdi.sim import airdata as sa

X0 = np.array([90.0, 0.056, 0.0, 0.0, 0.0037, 0.0])  # Lu et al. (50)
COLD = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # (52)
P0_WIDE = np.diag([1e4, 1e-2, 1e-2, 1e-2, 1e-2, 1e-2])


def _spd(rng: np.random.Generator) -> np.ndarray:
    A = rng.standard_normal((6, 6)) * np.array([0.3, 0.01, 0.01, 0.01, 0.01, 0.01])
    return A @ A.T + 1e-6 * np.eye(6)


def test_augmented_points_reproduce_predicted_mean_and_covariance():
    """The 25 points of (35) with our weights give, for a linear output, y_hat = x_{k|k-1} (33)
    and P_xy = P_yy - R = P_{k|k-1} (34) exactly; also through a linear vane model H."""
    rng = np.random.default_rng(1)
    for vane in (None, VaneModel(c_alpha0=0.01, c_up=0.1, c_beta0=-0.01, c_si=0.05)):
        f = AtsUkf(UkfTuning(), AtsConfig(), X0, _spd(rng), vane)
        u = trim_inputs(X0) + np.array([0.5, 0.2, -0.3, 0.05, 0.02, -0.01])
        f.u_prev = u
        Xp, xp, Pp = f.time_update(u, 0.01)
        yh, Pxy, Pyy = f.output_prediction(Xp, xp, u)
        H = np.eye(6)
        if vane is not None:
            H[1, 1], H[2, 2] = 1 + vane.c_up, 1 + vane.c_si
        np.testing.assert_allclose(Pxy, Pp @ H.T, rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(Pyy - f.R, H @ Pp @ H.T, rtol=1e-9, atol=1e-14)
        ref = H @ xp + (0 if vane is None else np.array([0, 0.01, -0.01, 0, 0, 0]))
        np.testing.assert_allclose(yh, ref, rtol=1e-12, atol=1e-12)
        assert f.wm_a.sum() == pytest.approx(1.0) and f.wm.sum() == pytest.approx(1.0)
        assert Xp.shape == (6, 13)


def test_paper_literal_weights_would_halve_the_covariance():
    """Why we do not take (31) with L -> L^a = 2L for the 25 points: with nu = sqrt(L + gamma_0)
    the non-central weight ratio is (L + gamma_0) / (L^a + gamma_0^a) = 1/2 for kappa = 0."""
    L, a2 = 6, 0.8**2
    g, ga = a2 * L - L, a2 * 2 * L - 2 * L
    w_paper = 1 / (2 * (2 * L + ga))
    w_ours = 1 / (2 * (L + g))
    assert w_paper / w_ours == pytest.approx(0.5)
    f = AtsUkf(UkfTuning(), AtsConfig(), X0, np.eye(6) * 1e-3)
    assert f.wm_a[1] == pytest.approx(w_ours)


def test_sqrt_qd_is_g_q_gt_dt():
    f = AtsUkf(UkfTuning(), AtsConfig(), X0, np.eye(6) * 1e-3)
    f.u_prev = trim_inputs(X0)
    _, xp, _ = f.time_update(trim_inputs(X0), 0.02)
    from groundfdi.methods.airdata_model import noise_matrix

    G = noise_matrix(xp)
    Qd = G @ np.diag(np.asarray(UkfTuning().sigma_w) ** 2) @ G.T * 0.02
    np.testing.assert_allclose(f._sqrtQ @ f._sqrtQ.T, Qd, rtol=1e-10, atol=1e-22)


def test_rts_update_does_not_use_the_faulty_outputs():
    """(57)-(60): with F = [I_3 0]^T the state update uses only gamma_{m-p}; a change of the
    V, alpha, beta measurements moves the fault estimate one for one and the state not at all."""
    rng = np.random.default_rng(2)
    P = _spd(rng)
    u = trim_inputs(X0)
    y = X0 + np.array([0.1, 0.001, -0.001, 0.002, -0.001, 0.001])
    res = []
    for dy in (np.zeros(6), np.array([3.0, 0.02, -0.01, 0, 0, 0])):
        f = AtsUkf(UkfTuning(), AtsConfig(variant="rts"), X0, P)
        f.u_prev = u
        r = f.step(u, y + dy, 0.01)
        res.append((f.x.copy(), r.f_hat.copy()))
    np.testing.assert_allclose(res[0][0], res[1][0], atol=1e-12)
    np.testing.assert_allclose(res[1][1] - res[0][1], [3.0, 0.02, -0.01], atol=1e-12)


def _run(fl: sa.Flight, variant: str, x0: np.ndarray, P0: np.ndarray, **cfg: object) -> dict:
    f = AtsUkf(UkfTuning(), AtsConfig(variant=variant, **cfg), x0, P0)  # type: ignore[arg-type]
    f.u_prev = fl.u_m[0]
    n = len(fl.t)
    X, FH, FB, FL, M = (np.zeros((n, 6)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3), bool),
                        np.zeros(n, int))
    X[0] = x0
    for k in range(1, n):
        r = f.step(fl.u_m[k], fl.y_m[k], fl.t[k] - fl.t[k - 1])
        X[k], FH[k], FB[k], FL[k], M[k] = f.x, r.f_hat, r.f_bar, r.flags, r.mode
    return {"x": X, "f_hat": FH, "f_bar": FB, "flags": FL, "mode": M}


@pytest.fixture(scope="module")
def bias_flight() -> sa.Flight:
    """Table 1's first fault only (V bias 2 m/s, 10-20 s), 22 s, seeded."""
    return sa.sample(sa.FlightParams(duration_s=22.0, seed=3, faults=sa.table1_faults()[:1]))


def test_rts_ukf_is_sensitive_to_the_initial_error_and_ats_ukf_is_not(bias_flight):
    """Figs. 1-2: the RTS-UKF from the true x_0 (50) estimates f_V without bias; from (51) the
    AoA error of 0.056 rad stays in f_alpha, from (52) the 89 m/s error stays in f_V. The ATS-UKF
    from (52) estimates the states and f_V as well as the RTS-UKF from the truth."""
    fl = bias_flight
    t = fl.t
    win = (t > 11) & (t < 19)
    late = t > 5
    P0 = 1e-3 * np.eye(6)  # the paper's
    true = _run(fl, "rts", X0, P0)
    e_true = true["f_hat"][win, 0] - fl.f[win, 0]
    assert abs(e_true.mean()) < 0.02 and e_true.std() < 0.2
    off51 = _run(fl, "rts", np.array([90.0, 0, 0, 0, 0, 0]), P0)
    assert abs((off51["f_hat"][late, 1] - fl.f[late, 1]).mean() - 0.056) < 0.01  # alpha error kept
    cold = _run(fl, "rts", COLD, P0)
    assert (cold["f_hat"][win, 0] - fl.f[win, 0]).mean() > 80.0  # the 89 m/s initial error
    assert np.abs(cold["x"][late, 0] - fl.x[late, 0]).min() > 80.0
    ats = _run(fl, "ats", COLD, P0_WIDE)
    e = ats["f_bar"][win, 0] - fl.f[win, 0]
    assert abs(e.mean()) < 0.02 and e.std() < 0.2
    assert np.all(np.abs(ats["x"][late, :3] - fl.x[late, :3]).max(axis=0) < [0.1, 0.003, 0.003])
    # the initial update lasts a full window and a bit, then FDI runs
    n_init = int((ats["mode"][1:] == MODE_INIT).sum())
    assert 10 < n_init < 100
    assert not ats["flags"][(t > 1) & (t < 10)].any()  # no alarm before the fault
    assert ats["flags"][win, 0].all() and not ats["flags"][win, 1:].any()
    assert set(np.unique(ats["mode"][win])) == {MODE_RTS}
    assert set(np.unique(ats["mode"][(t > 2) & (t < 10)])) == {MODE_UKF}


def test_fault_columns_all_is_the_papers_rts_update(bias_flight):
    """With fault_columns = "all" a V fault also stops the alpha/beta measurement updates: the
    alpha and beta fault estimates are then the (noisy) innovations, with unit-size weights."""
    fl = bias_flight
    r = _run(fl, "ats", COLD, P0_WIDE, fault_columns="all")
    win = (fl.t > 11) & (fl.t < 19)
    assert np.all(r["f_hat"][win, 1] != 0.0)
    assert np.all(r["f_bar"][win, 1] == 0.0)  # (67): weighted by F_A = 0
    assert abs((r["f_bar"][win, 0] - 2.0).mean()) < 0.02


def test_missing_outputs_are_left_out():
    """A step without the V measurement updates neither C_V nor uses V; with no measurement at
    all it is a prediction only."""
    u = trim_inputs(X0)
    f = AtsUkf(UkfTuning(), AtsConfig(), X0, np.eye(6) * 1e-4)
    f.u_prev = u
    rng = np.random.default_rng(5)
    for _ in range(15):
        f.step(u, X0 + rng.standard_normal(6) * 1e-3, 0.01)
    c_before = f.C.copy()
    avail = np.array([False, True, True, True, True, True])
    r = f.step(u, X0 + np.array([50.0, 0, 0, 0, 0, 0]), 0.01, avail)
    assert r.C[0] == c_before[0] and np.isnan(r.innovation[0])
    assert abs(f.x[0] - X0[0]) < 0.05  # the 50 m/s outlier was not used
    P_before = f.P.copy()
    r = f.step(u, X0, 0.01, np.zeros(6, bool))
    assert r.used == 0 and np.all(np.diag(f.P) > np.diag(P_before) - 1e-15)


def test_rewind_takes_the_leaked_drift_back_out():
    """Before a drift is detected the UKF update absorbs part of it into the state; the paper's
    filter then estimates the fault short by that much for the rest of the window. Undoing the
    sensor's own corrections of the last 5 s at detection removes most of that bias."""
    drift = sa.SensorFault("airspeed", "drift", 5.0, 14.0, -0.2)
    fl = sa.sample(sa.FlightParams(duration_s=14.0, seed=21, faults=(drift,)))
    win = (fl.t > 10.0) & (fl.t < 14.0)
    errs = {}
    for rw in (0.0, 5.0):
        r = _run(fl, "ats", COLD, P0_WIDE, rewind_s=rw)
        assert r["flags"][win, 0].all()
        errs[rw] = (r["f_bar"][win, 0] - fl.f[win, 0]).mean()
    assert errs[0.0] > 0.06  # estimate short of the (negative) drift by the leaked part
    assert abs(errs[5.0]) < 0.3 * errs[0.0]
