"""The synthetic angles (methods/synthetic_angles.py): the flight-path alpha against an independent
rotation, and the decision on seeded point-mass data: a vane fault flagged, a gust, a flap change
and a pitot bias not."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from groundfdi.calibrate.airdata_synthetic import BIN_EDGES, N_BINS, spread
from groundfdi.methods.synthetic_angles import (
    SyntheticAngleMonitor,
    SyntheticConfig,
    flight_path_alpha,
    likelihood_margin,
    noise_moments,
    regressors,
    solve_models,
)


def test_flight_path_alpha_inverts_the_body_air_velocity() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        a, b = rng.uniform(-0.1, 0.25), rng.uniform(-0.15, 0.15)
        phi, theta, psi = rng.uniform(-0.9, 0.9), rng.uniform(-0.3, 0.4), rng.uniform(-3, 3)
        vb = 40.0 * np.array([math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b)])
        vned = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix() @ vb
        assert float(flight_path_alpha(theta, phi, b, vned[2], 40.0)) == pytest.approx(a, abs=1e-9)


def test_likelihood_margin_sides() -> None:
    s = math.radians(0.3)
    d = math.radians(1.0)
    assert likelihood_margin(d, d, s) > 2.0  # the path agrees: the vane
    assert likelihood_margin(d, 0.0, s) < -2.0  # the path did not move: the configuration
    assert likelihood_margin(d, -d, s) < 0.0


# ---------------------------------------------------------------- seeded point-mass flight
M, S, CL0, CLA, CYB = 750.0, 14.9, 0.3, 4.9, -0.35
RHO, DT = 1.2, 0.02
C_UP, C_A0, X_V, Y_V = 0.08, 0.005, 0.6, 4.6


def flight(n: int, seed: int, gust: float = 0.0, flap_cl: float = 0.0, vane_bias: float = 0.0,
           pitot: float = 0.0, onset: int = 0, slow: tuple[int, int] = (0, 0), slow_v: float = 27.0,
           ssa_drift: float = 0.0) -> dict[str, np.ndarray]:
    """Level flight at 45 m/s with a weave in bank and speed, at ``slow_v`` in the samples ``slow``
    (a climb's dynamic pressure, a third of the cruise's); from ``onset`` on: a vertical gust
    (``gust`` m/s), a flap lift increment, an AoA vane bias, a sideslip vane drift [rad/s] (up to
    0.1 rad, Table 2), a pitot bias."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    after = t >= onset * DT
    V = 45.0 + 3.0 * np.sin(2 * np.pi * t / 60.0)
    V[slice(*slow)] = slow_v
    phi = 0.4 * np.sin(2 * np.pi * t / 40.0)
    p = np.gradient(phi, DT)
    q = 0.02 * np.sin(2 * np.pi * t / 7.0)
    r = 9.81 * np.tan(phi) / V
    qbar = 0.5 * RHO * V * V
    cl = M * 9.81 / np.cos(phi) / (qbar * S)
    dcl = flap_cl * after
    alpha = (cl - CL0 - dcl) / CLA  # the autopilot holds the lift
    w_g = gust * after * np.sin(2 * np.pi * t / 3.0)
    alpha_air = alpha + w_g / V  # the gust: air-relative alpha changes, the lift with it
    fz = -qbar * S * (CL0 + dcl + CLA * alpha_air) / M + 0.25 * rng.standard_normal(n)
    beta = 0.01 * np.sin(2 * np.pi * t / 11.0)
    fy = qbar * S * CYB * beta / M + 0.25 * rng.standard_normal(n)
    theta = alpha  # level: gamma = 0 (inertial path), the gust is air motion
    vd = 0.05 * rng.standard_normal(n)
    alpha_v = (1 + C_UP) * alpha_air + C_A0 + (p * Y_V - q * X_V) / V + vane_bias * after
    alpha_v += math.radians(0.15) * rng.standard_normal(n)
    beta_v = beta + math.radians(0.15) * rng.standard_normal(n)
    beta_v += np.clip(ssa_drift * (t - onset * DT), -0.1, 0.1) * after
    v_m = V + pitot * after
    return {"t": t, "V": v_m, "qbar": 0.5 * RHO * v_m * v_m, "fy": fy, "fz": fz, "p": p, "q": q, "r": r,
            "phi": phi, "theta": theta, "vd": vd, "alpha_v": alpha_v, "beta_v": beta_v}


def fitted_monitor() -> tuple[SyntheticAngleMonitor, np.ndarray]:
    """Coefficients by least squares on the smoothed columns of a fault-free flight, the envelope
    and the thresholds as calibrate sets them (groundfdi/calibrate/airdata_synthetic.py)."""
    f = flight(30000, seed=1)
    mon = SyntheticAngleMonitor(None, SyntheticConfig(threshold=(1e30, 1e30), sigma_path=1.0))
    ys, rows, noise = [], [], []
    for k in range(len(f["t"])):
        run(mon, f, k)
        ys.append(mon.y.copy())
        rows.append(mon.rows.copy())
        noise.append(mon.regressor_noise(0.25, f["qbar"][k]))
    Y, X = np.array(ys), np.array(rows)
    env = np.array([[X[:, 0, 1].min(), X[:, 0, 1].max()], [X[:, 1, 1].min(), X[:, 1, 1].max()]])
    mon.coef = solve_models(np.einsum("nki,nkj->kij", X, X), np.einsum("nki,nk->ki", X, Y),
                            noise_moments(np.array(noise), X[:, 0, 1]), X[:, 0].T @ X[:, 1], X[:, 0].T @ Y[:, 1])
    mon.reset()
    dev = np.array([run(mon, f, k, env)[1] for k in range(len(f["t"]))])[1000:]
    mon.cfg.threshold = (1.25 * np.abs(dev[:, 0]).max(), 1.25 * np.abs(dev[:, 2]).max())
    mon.cfg.sigma_path = float(np.sqrt(np.mean(dev[:, 1] ** 2)))
    return mon, env


def run(mon: SyntheticAngleMonitor, f: dict[str, np.ndarray], k: int,
        env: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    ap = flight_path_alpha(f["theta"][k], f["phi"][k], f["beta_v"][k], f["vd"][k], f["V"][k])
    rows = regressors(f["fy"][k], f["fz"][k], f["p"][k], f["q"][k], f["r"][k], f["V"][k], f["qbar"][k], ap,
                      env)[0]
    return mon.update(f["t"][k], f["alpha_v"][k], f["beta_v"][k], rows, True), mon.deviation.copy()


def flags_of(f: dict[str, np.ndarray], fitted: tuple[SyntheticAngleMonitor, np.ndarray]) -> np.ndarray:
    mon, env = fitted
    mon.reset()
    return np.array([run(mon, f, k, env)[0] for k in range(len(f["t"]))])


@pytest.fixture(scope="module")
def monitor() -> tuple[SyntheticAngleMonitor, np.ndarray]:
    return fitted_monitor()


def test_fit_recovers_the_lift_slope_and_the_boom(monitor: tuple[SyntheticAngleMonitor, np.ndarray]) -> None:
    mon, env = monitor
    a0, a1, a2, a3, a4 = mon.coef[0]
    # the slope at the middle of the envelope, m / (S C_La) with the up-wash (the linear lift of
    # this flight: a narrow range, so a_1 and a_4 are each ill-determined, their slope is not)
    x_mid = env[0].mean()
    assert a1 + 2.0 * a4 * x_mid == pytest.approx((1 + C_UP) * M / (S * CLA), rel=0.03)
    assert a2 == pytest.approx(Y_V, rel=0.1) and a3 == pytest.approx(-X_V, abs=0.3)
    b1, b4 = mon.coef[2][1], mon.coef[2][4]
    assert b1 + b4 * x_mid == pytest.approx(M / (S * CYB), rel=0.1)


def test_vane_bias_flagged_gust_flap_and_pitot_not(monitor: tuple[SyntheticAngleMonitor, np.ndarray]) -> None:
    n, onset = 9000, 3000
    bias = flags_of(flight(n, 11, vane_bias=math.radians(1.0), onset=onset), monitor)
    assert bias[onset + 150:, 0].mean() > 0.95  # within 3 s of the onset, then held
    assert not bias[:onset, 0].any()
    for kw in ({"gust": 3.0}, {"flap_cl": 0.15}, {"pitot": 3.0}):
        fl = flags_of(flight(n, 12, onset=onset, **kw), monitor)
        assert not fl[:, 0].any(), kw
    side = flags_of(flight(n, 13, onset=onset), monitor)
    assert not side[:, 1].any()


def side_deviations(f: dict[str, np.ndarray], fitted: tuple[SyntheticAngleMonitor, np.ndarray],
                    knee: float = 0.0, threshold: float = 1e30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """d_side, qbar and the sideslip flags over ``f`` with T_beta(qbar) = threshold sqrt(1 + (knee / qbar)^2)."""
    mon, env = fitted
    cfg = mon.cfg
    saved = cfg.threshold, cfg.knee
    cfg.threshold, cfg.knee = (1e30, threshold), (0.0, knee)
    mon.reset()
    d, fl = [], []
    for k in range(len(f["t"])):
        ap = flight_path_alpha(f["theta"][k], f["phi"][k], f["beta_v"][k], f["vd"][k], f["V"][k])
        rows = regressors(f["fy"][k], f["fz"][k], f["p"][k], f["q"][k], f["r"][k], f["V"][k], f["qbar"][k], ap,
                          env)[0]
        fl.append(mon.update(f["t"][k], f["alpha_v"][k], f["beta_v"][k], rows, True, f["qbar"][k])[1])
        d.append(mon.deviation[2])
    cfg.threshold, cfg.knee = saved
    return np.array(d), f["qbar"], np.array(fl)


def test_threshold_that_follows_qbar_keeps_a_long_climb_quiet_and_a_cruise_bias_seen(
        monitor: tuple[SyntheticAngleMonitor, np.ndarray]) -> None:
    """Calibration as calibrate does it on a flight with one short climb (20 s at 27 m/s): a
    constant T_beta (the first version: 1.25 x the largest deviation) is exceeded by the
    accelerometer noise in a held-out climb that is slower and longer (2 min at 24 m/s: the same
    side-force residual over a smaller dynamic pressure); T_beta(qbar) is not, and a sideslip
    drift in cruise (Table 2's -0.01 rad/s) is still flagged within the paper's 6 s."""
    settle = int(SyntheticConfig().settle_s / DT)
    d, qbar, _ = side_deviations(flight(10000, 21, slow=(5000, 6000)), monitor)
    d, qbar = np.abs(d[settle:]), qbar[settle:]
    w = 1.0 / qbar**2
    edges = BIN_EDGES
    maxima = np.zeros(N_BINS)
    np.maximum.at(maxima, np.clip(np.searchsorted(edges, qbar) - 1, 0, N_BINS - 1), d)
    sigma0, c = spread(np.r_[d.size, w.sum(), w @ w, d @ d, w @ (d * d), maxima])
    knee = c / sigma0
    assert knee > 800.0  # the force part dominates below the cruise's 1200 Pa: the noise is a force
    z = 1.25 * np.max(maxima / (sigma0 * np.hypot(1.0, knee / edges[1:])))
    t_const = 1.25 * d.max()

    climb = flight(8000, 22, slow=(1500, 7500), slow_v=24.0)
    d_climb, _, flags = side_deviations(climb, monitor, knee, z * sigma0)
    assert (np.abs(d_climb[settle:]) > t_const).any()  # the first version's constant T alarms in the climb
    assert not flags.any()
    drift = flight(3000, 23, onset=2000, ssa_drift=-0.01)
    _, _, flags = side_deviations(drift, monitor, knee, z * sigma0)
    assert not flags[:2000].any() and flags[2300:].all()  # from 6 s after the onset on


def test_no_aoa_flag_above_the_calibrated_lift_range(monitor: tuple[SyntheticAngleMonitor, np.ndarray]) -> None:
    """The lift model fitted in cruise (x_L 0.007-0.010) is not trusted in a slow climb (27 m/s:
    x_L 0.024): a 2 deg AoA vane bias there is not flagged, the same bias back in cruise is."""
    mon, env = monitor
    saved = mon.cfg.lift_range
    mon.cfg.lift_range = (float(env[0, 0]), float(env[0, 1]))
    try:
        f = flight(6000, 31, vane_bias=math.radians(2.0), onset=1500, slow=(1000, 3500))
        fl = flags_of(f, monitor)
    finally:
        mon.cfg.lift_range = saved
    assert not fl[:3500, 0].any()
    assert fl[3800:, 0].mean() > 0.95  # back in cruise (the filters settled within 6 s)
