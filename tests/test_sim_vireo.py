"""Vireo simulator: lateral (16)/(17) and longitudinal (15) model, actuator, delay,
controllers, turbulence, faults, logs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from pymavlink import mavutil

from groundfdi.sim import T0_UNIX, load_scenarios, simulate
from groundfdi.sim.vireo import (
    A_LAT,
    A_LON,
    B_LAT2,
    B_LON,
    IX_Q,
    IX_U,
    IX_W,
    NX,
    PWM_CHANNEL_LEFT,
    PWM_CHANNEL_RIGHT,
    PWM_SIGN,
    PWM_TRIM_US,
    PWM_US_PER_DEG,
    VIREO_SCENARIOS,
    StuckElevon,
    VireoFlight,
    VireoPlant,
    VireoRun,
    dryden_gusts,
    dryden_lateral,
    dryden_vertical,
    dryden_vertical_gust,
    scenario_params,
    simulate_vireo,
    van_loan,
)

DEG = math.pi / 180.0


def _calm(**kw: object) -> VireoFlight:
    return VireoFlight(turbulence="none", **kw)  # type: ignore[arg-type]


def _open_loop(p: VireoFlight, n: int, k0: int, dl: float, dr: float, force: bool = False
               ) -> tuple[np.ndarray, VireoPlant]:
    """Plant states at each tick; commands step from trim to (dl, dr) at tick k0."""
    plant = VireoPlant(p)
    trim = math.radians(p.elevator_trim_deg)
    xs = np.empty((n + 1, NX))
    xs[0] = plant.X
    for k in range(n):
        cl, cr = (dl, dr) if k >= k0 else (trim, trim)
        plant.step(cl, cr, force_substeps=force)
        xs[k + 1] = plant.X
    return xs, plant


def _continuous_reference(p: VireoFlight, t: np.ndarray, t_switch: float, dl: float, dr: float) -> np.ndarray:
    """Independent RK integration of the continuous 11-state model (lateral (16)/(17),
    servos, short period (15) on the surface elevator minus trim, speed u coupled through
    Z_u = -2g/V) with the input switching from trim to (dl, dr) at t_switch (command time +
    delay); no limits reached, no gusts, no gravity forcing."""
    w, z = p.actuator_omega, p.actuator_zeta
    trim = math.radians(p.elevator_trim_deg)

    def f(tt: float, x: np.ndarray, ul: float, ur: float) -> np.ndarray:
        dx = np.empty(11)
        dx[:4] = A_LAT @ x[:4] + B_LAT2 @ np.array([x[4], x[6]])
        dx[4], dx[5] = x[5], w * w * (ul - x[4]) - 2 * z * w * x[5]
        dx[6], dx[7] = x[7], w * w * (ur - x[6]) - 2 * z * w * x[7]
        dx[8:10] = A_LON @ x[8:10] + B_LON * (0.5 * (x[4] + x[6]) - trim)
        dx[9] += -2 * 9.80665 / p.airspeed * x[10]
        dx[10] = p.x_u * x[10]
        return dx

    x0 = np.zeros(11)
    x0[4] = x0[6] = trim
    before = t[t <= t_switch]
    after = t[t > t_switch]
    out = [np.tile(x0, (len(before), 1))]
    sol = scipy.integrate.solve_ivp(f, (t_switch, t[-1]), x0, t_eval=after, args=(dl, dr),
                                    rtol=1e-10, atol=1e-12, method="DOP853")
    out.append(sol.y.T)
    return np.vstack(out)


def test_open_loop_step_matches_continuous_model_and_steady_state() -> None:
    p = _calm()
    T = 1.0 / p.control_hz
    trim = math.radians(p.elevator_trim_deg)
    da = 1.0 * DEG  # virtual aileron +1 deg: right TE down, left TE up
    k0, n = 10, int(100 * p.control_hz)  # 100 s = 12 spiral-mode time constants
    xs, plant = _open_loop(p, n, k0, trim - da, trim + da)
    assert plant.substepped == 0  # far from limits: exact path throughout
    # transient (first 3 s): exact ZOH discretisation vs RK on the continuous model
    m = int(3 * p.control_hz)
    t = np.arange(m + 1) * T
    ref = _continuous_reference(p, t, k0 * T + p.delay_s, trim - da, trim + da)
    scale = np.abs(ref).max(axis=0)
    assert np.all(np.abs(xs[: m + 1] - ref).max(axis=0) <= 1e-6 * scale + 1e-10)
    # sign: positive delta_a (right elevon down) rolls left (B_lat[1] = -201)
    assert xs[k0 + 20, 1] < -0.05
    # steady state of (16): x = -A^-1 B_lat2 u (the model is stable)
    x_ss = -np.linalg.solve(A_LAT, B_LAT2 @ np.array([trim - da, trim + da]))
    np.testing.assert_allclose(xs[-1, :4], x_ss, rtol=1e-4, atol=1e-8)
    assert x_ss[3] < 0  # settles in a left bank


def test_delay_is_005s_between_command_and_actuator() -> None:
    p = _calm()
    T = 1.0 / p.control_hz
    trim = math.radians(p.elevator_trim_deg)
    k0 = 20
    xs, _ = _open_loop(p, 40, k0, trim + 2 * DEG, trim)
    t = np.arange(41) * T
    moved = np.abs(xs[:, 4] - trim) > 1e-12
    first = int(np.argmax(moved))
    # input switches at k0 T + 0.05 s = tick k0 + 4.6 at 92 Hz: still at trim at tick k0 + 4
    assert t[first - 1] <= k0 * T + p.delay_s < t[first]
    assert not moved[: first].any()
    assert xs[first - 1, 4] == trim
    # the right elevon, not commanded, never moves
    assert np.all(xs[:, 6] == trim)


def test_actuator_step_response_is_the_second_order_servo() -> None:
    p = _calm()
    T = 1.0 / p.control_hz
    trim = math.radians(p.elevator_trim_deg)
    step = 5 * DEG
    k0, n = 5, 40
    xs, _ = _open_loop(p, n, k0, trim + step, trim)
    t = np.arange(n + 1) * T - (k0 * T + p.delay_s)
    w, z = p.actuator_omega, p.actuator_zeta
    wd = w * math.sqrt(1 - z * z)
    tt = np.clip(t, 0.0, None)
    y = 1 - np.exp(-z * w * tt) * (np.cos(wd * tt) + z / math.sqrt(1 - z * z) * np.sin(wd * tt))
    np.testing.assert_allclose((xs[:, 4] - trim) / step, y, atol=1e-9)
    # bandwidth: ~63 % of the step within 1/(zeta w) + delay, 2.3 % overshoot for zeta = 0.77
    overshoot = ((xs[:, 4] - trim) / step).max() - 1.0
    assert 0.015 < overshoot < 0.03


def test_actuator_frequency_response_and_bandwidth() -> None:
    """Sinusoidal commands at the control rate: the fundamental of the surface position
    is G_a(jw) times the zero-order hold sinc(wT/2) e^{-jwT/2} and the delay e^{-jw tau}
    (the ZOH images alias back at about 0.2 %); -3 dB at w_bw = 57.3 rad/s for z = 0.77."""
    p = _calm()
    T = 1.0 / p.control_hz
    trim = math.radians(p.elevator_trim_deg)
    w_a, z = p.actuator_omega, p.actuator_zeta
    w_bw = w_a * math.sqrt(1 - 2 * z * z + math.sqrt((1 - 2 * z * z) ** 2 + 1))
    assert w_bw == pytest.approx(57.3, abs=0.1)
    amp = 2.0 * DEG
    for w in (10.0, w_bw):
        plant = VireoPlant(p)
        n = int(4.0 / T)
        t = np.arange(n) * T
        y = np.empty(n)
        for k in range(n):
            y[k] = plant.X[4]
            plant.step(trim + amp * math.sin(w * k * T), trim)
        assert plant.substepped == 0
        keep = t > 1.0
        basis = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep]), np.ones(keep.sum())])
        (a, b, _), *_ = np.linalg.lstsq(basis, y[keep], rcond=None)
        got = complex(a, b) / amp  # y ~ Im(H e^{jwt}) = |H| sin(wt + arg H)
        s_ = 1j * w
        want = w_a**2 / (s_**2 + 2 * z * w_a * s_ + w_a**2) * np.sinc(w * T / 2 / math.pi) \
            * np.exp(-1j * w * (T / 2 + p.delay_s))
        assert abs(got) == pytest.approx(abs(want), rel=0.01)
        assert np.angle(got / want) == pytest.approx(0.0, abs=math.radians(1.0))
    # at the bandwidth, the servo alone passes 1/sqrt(2)
    s_ = 1j * w_bw
    assert abs(w_a**2 / (s_**2 + 2 * z * w_a * s_ + w_a**2)) == pytest.approx(1 / math.sqrt(2), rel=1e-3)


def test_rate_and_position_limits() -> None:
    p = _calm()
    T = 1.0 / p.control_hz
    trim = math.radians(p.elevator_trim_deg)
    hi = math.radians(p.elevon_max_deg)
    xs, plant = _open_loop(p, 60, 5, hi, math.radians(p.elevon_min_deg))
    assert plant.substepped > 0
    rate = np.diff(xs[:, 4]) / T
    lim = math.radians(p.elevon_rate_deg_s)
    assert rate.max() <= lim * (1 + 1e-9)
    assert rate.max() > 0.99 * lim  # a 21 deg step saturates the 338 deg/s rate limit
    assert xs[:, 4].max() == pytest.approx(hi, abs=1e-12)  # overshoot clipped at +20 deg
    assert xs[:, 6].min() >= math.radians(p.elevon_min_deg) - 1e-12
    assert np.abs(xs[:, 5]).max() <= lim + 1e-12
    # far from the limits, the sub-stepped path is the exact path
    a, _ = _open_loop(p, 100, 5, trim - 1 * DEG, trim + 1 * DEG)
    b, _ = _open_loop(p, 100, 5, trim - 1 * DEG, trim + 1 * DEG, force=True)
    np.testing.assert_allclose(a, b, atol=1e-10)


def test_dryden_filters_have_the_specified_variance() -> None:
    v0, b = 15.4, 0.97
    f, gw, c, qc, sc = dryden_lateral(v0, 60.0, "light", span=b)
    assert sc["sigma_w"] == pytest.approx(0.1 * 15 * 0.514444)
    # continuous stationary covariance: F P + P F^T + Gw Qc Gw^T = 0
    pc = scipy.linalg.solve_continuous_lyapunov(f, -gw @ qc @ gw.T)
    var = c @ pc @ c.T
    assert var[0, 0] == pytest.approx(sc["sigma_v"] ** 2, rel=1e-9)
    # rolling gust, from integrating its PSD (MIL-F-8785C):
    # sigma_p^2 = sigma_w^2 0.8 (pi L_w / 4b)^(1/3) pi^2 / (8 b L_w)
    lw = sc["L_w"]
    var_p = sc["sigma_w"] ** 2 * 0.8 * (math.pi * lw / (4 * b)) ** (1 / 3) * math.pi**2 / (8 * b * lw)
    assert var[1, 1] == pytest.approx(var_p, rel=1e-9)
    # the exact discretisation keeps the same stationary covariance
    phi, qd = van_loan(f, gw, qc, 1 / 92)
    pd = scipy.linalg.solve_discrete_lyapunov(phi, qd)
    np.testing.assert_allclose(c @ pd @ c.T, var, rtol=1e-6)
    _, _, _, _, mod = dryden_lateral(v0, 60.0, "moderate", span=b)
    assert mod["sigma_v"] == pytest.approx(2 * sc["sigma_v"])


def test_gust_sequence_is_the_discrete_recursion_with_the_right_spread() -> None:
    p = VireoFlight(turbulence="light")
    g = dryden_gusts(p, 92 * 3600, np.random.default_rng(1))  # one hour at 92 Hz
    f, gw, c, qc, sc = dryden_lateral(p.airspeed, p.height_agl, "light")
    var = c @ scipy.linalg.solve_continuous_lyapunov(f, -gw @ qc @ gw.T) @ c.T
    # over 30 seeds the 1 h sample std of v_g scatters by 3.4 %: margin 8 % (2.3 sigma)
    assert g[:, 0].std() == pytest.approx(sc["sigma_v"], rel=0.08)
    assert g[:, 1].std() == pytest.approx(math.sqrt(var[1, 1]), rel=0.03)
    assert abs(g[:, 0].mean()) < 0.15 * sc["sigma_v"]
    # the IIR form is the state recursion x+ = Phi x + w started at x = 0 (checked on a
    # short run against a direct loop with the same draws, burn-in included)
    T = 1.0 / p.control_hz
    phi, qd = van_loan(f, gw, qc, T)
    burn = int(math.ceil(10.0 * sc["L_v"] / p.airspeed / T))
    w = np.random.default_rng(1).standard_normal((burn + 300, 3)) @ np.linalg.cholesky(qd).T
    x = np.zeros(3)
    direct = np.empty((burn + 300, 2))
    for k in range(burn + 300):
        direct[k] = c @ x
        x = phi @ x + w[k]
    np.testing.assert_allclose(g[:300], direct[burn:], rtol=1e-7, atol=1e-9)
    # same generator, shorter run: same prefix (the draws do not depend on the duration)
    np.testing.assert_array_equal(dryden_gusts(p, 500, np.random.default_rng(1)), g[:500])
    assert not np.any(dryden_gusts(VireoFlight(turbulence="none"), 50, np.random.default_rng(7)))
    no_roll = dryden_gusts(VireoFlight(rolling_gust=False), 500, np.random.default_rng(1))
    np.testing.assert_array_equal(no_roll[:, 0], g[:500, 0])
    assert not np.any(no_roll[:, 1])


@pytest.fixture(scope="module")
def calm_pattern() -> VireoRun:
    """2 min of the rectangular pattern in calm air (sensor noise on), seed 1."""
    return simulate_vireo(_calm(duration_s=120.0))


def test_controller_tracks_roll_command_in_calm_air(calm_pattern: VireoRun) -> None:
    # rectangular pattern, calm air, sensor noise on: wings level within 0.5 deg RMS
    run = calm_pattern
    s = run.signals
    err = np.degrees(s["roll_true"] - s["roll_cmd"])
    level = s["phase"] == 0
    assert level.sum() > 50 * 92
    assert np.sqrt(np.mean(err[level] ** 2)) < 0.5
    assert (s["phase"] == 1).sum() > 3 * 92  # it does turn
    # 0 -> 30 deg roll step (commanded at 30 deg/s): overshoot < 6 deg, within 1 deg after
    # 4 s and 0.5 deg after 6 s (closed-loop pairs -0.94 +- 1.12j and -1.92 +- 3.79j rad/s)
    run = simulate_vireo(_calm(duration_s=20.0, roll_schedule=((5.0, 30.0),)))
    phi = np.degrees(run["roll_true"])
    e = phi - np.degrees(run["roll_cmd"])
    assert 30.0 < phi.max() < 36.0
    assert np.abs(e[run.t > 9.0]).max() < 1.0
    assert np.abs(e[run.t > 11.0]).max() < 0.5


def test_light_turbulence_keeps_wings_level_on_average() -> None:
    run = simulate_vireo(VireoFlight(duration_s=120.0, seed=3, turbulence="light"))
    level = run["phase"] == 0
    assert level.sum() > 20 * 92
    assert abs(np.degrees(run["roll_true"][level]).mean()) < 1.5
    assert np.degrees(run["p_true"][level]).std() > 2.0  # the gusts do shake it


def test_same_seed_same_draws_and_46hz_is_a_subsample() -> None:
    a = simulate_vireo(VireoFlight(duration_s=20.0, seed=5))
    b = simulate_vireo(VireoFlight(duration_s=20.0, seed=5, telemetry_hz=46.0))
    c = simulate_vireo(VireoFlight(duration_s=20.0, seed=6))
    assert len(b.t) == (len(a.t) + 1) // 2
    for k in ("roll", "p", "r", "elevon_left_cmd", "v_gust"):
        np.testing.assert_array_equal(b[k], a[k][::2])
    assert not np.array_equal(a["p"], c["p"])
    with pytest.raises(ValueError):
        VireoFlight(telemetry_hz=50.0)


def test_stuck_fault_phase_selection() -> None:
    run = simulate_vireo(VireoFlight(duration_s=100.0, seed=2, faults=(
        StuckElevon("right", -7.0, 40.0, "turn"), StuckElevon("left", 2.0, 10.0, "level"))))
    assert {f.fault for f in run.faults} == {"right_elevon_stuck", "left_elevon_stuck"}
    for f in run.faults:
        j = int(round(f.t_start * 92))
        want = 1 if f.fault.startswith("right") else 0
        assert run["phase"][j] == want
        assert f.t_start >= (40.0 if want == 1 else 10.0)
        assert f.kind == "stuck" and f.units == "deg" and f.detect_within_s == 9.0
        side = "right" if want else "left"
        pos = run[f"elevon_{side}_pos"]
        after = run.t >= f.t_start + 0.3
        np.testing.assert_allclose(np.degrees(pos[after]), f.magnitude, atol=1e-3)


@pytest.fixture(scope="module")
def right_m5_run() -> VireoRun:
    """The fast path of the scenario vireo_right_stuck_m5_level (its seed is 2)."""
    return simulate_vireo(scenario_params("vireo_right_stuck_m5_level"))


@pytest.fixture(scope="module")
def right_m5_level(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    out = tmp_path_factory.mktemp("vireo") / "vireo_right_stuck_m5_level.tlog"
    return simulate("vireo_right_stuck_m5_level", out)


def test_scenarios_registered_and_deterministic(right_m5_level: tuple[Path, Path], tmp_path: Path) -> None:
    names = {n for n in load_scenarios() if n.startswith("vireo")}
    assert names == set(VIREO_SCENARIOS)
    log, truth = right_m5_level
    log2, truth2 = simulate("vireo_right_stuck_m5_level", tmp_path / "again.tlog")
    assert log.read_bytes() == log2.read_bytes()
    assert truth.read_text() == truth2.read_text()


def test_log_size_within_budget(right_m5_level: tuple[Path, Path]) -> None:
    log, _ = right_m5_level
    per_s = log.stat().st_size / VIREO_SCENARIOS["vireo_right_stuck_m5_level"].duration
    assert 6_000 < per_s < 10_000  # ATTITUDE + SERVO_OUTPUT_RAW at 92 Hz is ~8 kB/s
    assert max(sc.duration for sc in VIREO_SCENARIOS.values()) * per_s <= 2_000_000


def _decode(log: Path) -> dict[str, list]:
    m = mavutil.mavlink_connection(str(log), dialect="ardupilotmega")
    out: dict[str, list] = {"servo": [], "att": [], "first": None, "hud": [], "gpi": []}
    order: list[tuple[str, int]] = []
    while True:
        msg = m.recv_match(blocking=False)
        if msg is None:
            break
        ts = getattr(msg, "_timestamp", 0.0)
        if out["first"] is None:
            out["first"] = ts
        typ = msg.get_type()
        if typ == "SERVO_OUTPUT_RAW":
            out["servo"].append((ts, msg.time_usec / 1e6, getattr(msg, f"servo{PWM_CHANNEL_LEFT}_raw"),
                                 getattr(msg, f"servo{PWM_CHANNEL_RIGHT}_raw")))
            order.append(("S", msg.time_usec / 1000))
        elif typ == "ATTITUDE":
            out["att"].append((ts, msg.time_boot_ms / 1e3, msg.roll, msg.rollspeed, msg.pitch, msg.pitchspeed))
            order.append(("A", msg.time_boot_ms))
        elif typ == "VFR_HUD":
            out["hud"].append((ts, msg.alt, msg.climb, msg.throttle))
        elif typ == "GLOBAL_POSITION_INT":
            out["gpi"].append((ts, msg.alt / 1e3, msg.relative_alt / 1e3, msg.vz / 100.0))
    out["order"] = order
    return out


def test_stuck_elevon_visible_in_decoded_log(right_m5_level: tuple[Path, Path], right_m5_run: VireoRun) -> None:
    log, truth = right_m5_level
    fault = json.loads(truth.read_text())["faults"][0]
    assert fault["fault"] == "right_elevon_stuck" and fault["magnitude"] == -5.0
    assert fault["sensor"] == "elevon_right" and fault["pipeline"] == "elevons"
    d = _decode(log)
    assert d["first"] == pytest.approx(T0_UNIX)
    # SERVO_OUTPUT_RAW precedes ATTITUDE in every tick, with the same boot time
    order = d["order"]
    assert len(order) % 2 == 0
    for (a, ta), (b, tb) in zip(order[::2], order[1::2], strict=True):
        assert (a, b) == ("S", "A") and abs(ta - tb) <= 0.5
    sv = np.array(d["servo"], float)
    t = sv[:, 0] - d["first"]
    left = PWM_SIGN * (sv[:, 2] - PWM_TRIM_US) / PWM_US_PER_DEG
    right = PWM_SIGN * (sv[:, 3] - PWM_TRIM_US) / PWM_US_PER_DEG
    t0 = fault["t_start"]
    before = (t > t0 - 3) & (t < t0)  # the fault phase is "level": >= 3 s after a turn
    after = t > t0 + 10
    # level flight before: both elevons near the -1 deg trim
    assert abs(left[before].mean() + 1.0) < 1.0 and abs(right[before].mean() + 1.0) < 1.0
    # after: the roll loop drives the healthy left elevon to the stuck right position
    # (delta_a = (delta_r - delta_l)/2 ~ 0 holds the wings level), while the command
    # to the stuck right elevon goes the other way
    assert abs(left[after].mean() - fault["magnitude"]) < 1.0
    assert right[after].mean() > left[after].mean() + 4.0
    # the roll upset at the fault: right elevon trailing edge up (-1 -> -5 deg) rolls right
    att = np.array(d["att"], float)
    ta = att[:, 0] - d["first"]
    win = (ta > t0 + 0.1) & (ta < t0 + 0.4)
    pre = (ta > t0 - 3) & (ta < t0)
    assert att[win, 3].mean() - att[pre, 3].mean() > math.radians(15.0)
    # the fast path holds the same samples as the log (MAVLink quantisation aside)
    run = right_m5_run
    c = run.contract()
    np.testing.assert_array_equal(c["roll"], att[:, 2])
    np.testing.assert_array_equal(c["p"], att[:, 3])
    np.testing.assert_allclose(c["elevon_left"], np.radians(left), atol=1e-12)
    np.testing.assert_allclose(c["elevon_right"], np.radians(right), atol=1e-12)
    np.testing.assert_allclose(run.t_boot, att[:, 1], atol=5e-4)
    np.testing.assert_array_equal(c["pitch"], att[:, 4])
    np.testing.assert_array_equal(c["q"], att[:, 5])
    np.testing.assert_allclose(att[:, 4], run["pitch_true"], atol=6 * 0.2 * DEG)  # theta + noise
    # altitude and climb: VFR_HUD (4 Hz) and GLOBAL_POSITION_INT (5 Hz) carry the true h
    # of their sample, the same in both; NED vz = -climb
    p = run.params
    for rows, col_alt, col_climb, sign in ((d["hud"], 1, 2, 1.0), (d["gpi"], 1, 3, -1.0)):
        a = np.array(rows, float)
        j = np.rint((a[:, 0] - d["first"]) * p.telemetry_hz).astype(int)
        np.testing.assert_allclose(a[:, col_alt], p.alt_amsl + run["alt_true"][j], atol=2e-3)
        np.testing.assert_allclose(sign * a[:, col_climb], run["climb_true"][j], atol=0.006)
    gpi = np.array(d["gpi"], float)
    np.testing.assert_allclose(gpi[:, 2] - gpi[:, 1], p.height_agl - p.alt_amsl, atol=2e-3)
    assert np.ptp(gpi[:, 1]) > 1.0  # the stuck elevon lifts it a few metres
    assert [f.to_dict() for f in run.faults] == json.loads(truth.read_text())["faults"]


def test_project_decoder_with_the_vireo_profile_reads_what_was_simulated(
        right_m5_level: tuple[Path, Path], right_m5_run: VireoRun) -> None:
    """The PWM map here and in configs/vireo.toml agree: the Decoder gives run.contract()."""
    from logtools import decoded_signals

    log, _ = right_m5_level
    got = decoded_signals(log, "vireo")
    run = right_m5_run
    c = run.contract()
    for k in ("roll", "p", "r", "elevon_left", "elevon_right"):
        gt, gv = np.asarray(got[k][0]), np.asarray(got[k][1])
        assert gv.size == c[k].size, k
        np.testing.assert_allclose(gv, c[k], rtol=1e-6, atol=1e-9, err_msg=k)
        np.testing.assert_allclose(gt, run.t_boot, atol=2e-3, err_msg=k)  # SERVO: record time - offset
    # nav_roll at 10 Hz: the decoded values are samples of the command
    gv = np.asarray(got["roll_cmd"][1])
    assert 0.9 * 10 * run.t[-1] < gv.size < 1.1 * 10 * run.t[-1]
    assert set(np.round(gv, 6)) <= set(np.round(c["roll_cmd"], 6))


# --- longitudinal: short period (15), pitch / altitude loops, vertical gust -------------


def test_symmetric_elevator_step_follows_the_short_period_model() -> None:
    """Both elevons +1 deg (trailing edge down) open loop: [q, w] are G_lon (15) behind the
    servo and the 0.05 s delay; checked against scipy.signal.lsim of the continuous
    G_lon G_a (an independent integration); steady state -A_lon^-1 B_lon d_e; the lateral
    states do not move (delta_a = 0)."""
    import scipy.signal

    p = _calm()
    T = 1.0 / p.control_hz
    trim = math.radians(p.elevator_trim_deg)
    de = 1.0 * DEG
    k0, n = 10, int(4 * p.control_hz)
    xs, plant = _open_loop(p, n, k0, trim + de, trim + de)
    assert plant.substepped == 0
    assert np.abs(xs[:, :4]).max() < 1e-15  # round-off of the composed exponential only
    assert np.abs(xs[:, IX_U]).max() < 1e-15  # no gravity forcing in the bare plant
    # continuous G_lon G_a: x = [q, w, delta, delta'], input = actuator command - trim
    w, z = p.actuator_omega, p.actuator_zeta
    a = np.zeros((4, 4))
    a[:2, :2] = A_LON
    a[:2, 2] = B_LON
    a[2, 3] = 1.0
    a[3, 2:] = [-w * w, -2 * z * w]
    b = np.array([[0.0], [0.0], [0.0], [w * w]])
    sys = scipy.signal.StateSpace(a, b, np.eye(4), np.zeros((4, 1)))
    t = np.arange(n + 1) * T
    t_sw = k0 * T + p.delay_s
    tt = np.linspace(0.0, t[-1] - t_sw, 200_001)
    _, y, _ = scipy.signal.lsim(sys, np.full(tt.size, de), tt, interp=False)
    after = t > t_sw
    ref_q = np.interp(t[after] - t_sw, tt, y[:, 0])
    ref_w = np.interp(t[after] - t_sw, tt, y[:, 1])
    np.testing.assert_allclose(xs[after, IX_Q], ref_q, atol=2e-5 * np.abs(ref_q).max())
    np.testing.assert_allclose(xs[after, IX_W], ref_w, atol=2e-5 * np.abs(ref_w).max())
    assert np.abs(xs[~after, IX_Q]).max() < 1e-15
    # sign: trailing edge down pitches nose down (B_lon[0] = -185.7), w goes negative
    assert xs[k0 + 20, IX_Q] < -0.02
    x_ss = -np.linalg.solve(A_LON, B_LON * de)
    np.testing.assert_allclose(xs[-1, [IX_Q, IX_W]], x_ss, rtol=1e-4)
    assert x_ss[0] == pytest.approx(-3.54 * de, rel=0.01)  # (q / delta_e)_ss = -3.54 /s


def test_turn_trim_is_the_steady_coordinated_turn_of_the_short_period_model() -> None:
    """turn_trim(phi): [q, w]' = 0 on (15) with the gravity term, theta' = q cos(phi) - r
    sin(phi) = 0 with r = g sin(phi)/V, and h' = 0; more elevator up and more pitch with bank."""
    from groundfdi.sim.vireo import THETA0, turn_trim

    g, v0 = 9.80665, 15.4
    prev = (0.0, 0.0)
    for deg in (10.0, 20.0, 30.0):
        phi = deg * DEG
        q, de, dth = turn_trim(phi, v0)
        r = g * math.sin(phi) / v0  # turn rate g tan(phi)/V about the vertical: r = its cos(phi) part
        assert q * math.cos(phi) - r * math.sin(phi) == pytest.approx(0.0, abs=1e-12)
        w = (-A_LON[0, 0] * q - B_LON[0] * de) / A_LON[0, 1]
        assert A_LON[1, 0] * q + A_LON[1, 1] * w + B_LON[1] * de + g * math.cos(THETA0) * (math.cos(phi) - 1.0) \
            == pytest.approx(0.0, abs=1e-12)
        th = THETA0 + dth
        u0, w0 = v0 * math.cos(THETA0), v0 * math.sin(THETA0)
        assert u0 * math.sin(th) - (w0 + w) * math.cos(phi) * math.cos(th) == pytest.approx(0.0, abs=1e-12)
        assert de < prev[0] and dth > prev[1]
        prev = (de, dth)
    assert math.degrees(prev[0]) == pytest.approx(-1.67, abs=0.01)  # 30 deg bank


def test_pitch_loop_holds_altitude_in_calm_air(calm_pattern: VireoRun) -> None:
    """Rectangular pattern in calm air (sensor noise on): altitude within +-1.5 m of the
    start (measured -0.94 .. +0.27 m), airspeed within 0.5 m/s of trim, the attitude
    tracks the pitch command, and the turns fly with the nose higher (extra lift)."""
    run = calm_pattern
    s = run.signals
    assert np.abs(s["alt_true"]).max() < 1.5
    assert np.abs(s["u"]).max() < 0.5
    turn, level = s["phase"] == 1, s["phase"] == 0
    assert turn.sum() > 3 * 92 and level.sum() > 50 * 92
    e = np.degrees(s["pitch_true"] - s["pitch_cmd"])
    assert np.sqrt(np.mean(e[level] ** 2)) < 0.5
    assert s["pitch_true"][turn].mean() > s["pitch_true"][level].mean() + 0.3 * DEG
    # the symmetric command moves into the turns (feed-forward and loop), not only trim
    de = (s["elevon_left_cmd"] + s["elevon_right_cmd"]) / 2
    assert de[turn].mean() < de[level].mean() - 1.0 * DEG
    # climb is the derivative of the altitude (same truth), altitude measured with noise
    dh = np.gradient(s["alt_true"], run.t)
    np.testing.assert_allclose(dh[1:-1], s["climb_true"][1:-1], atol=0.02)
    assert np.std(s["altitude"] - s["alt_true"]) == pytest.approx(0.1, rel=0.1)


def test_altitude_step_settles() -> None:
    """Closed-loop altitude response: a disturbance-free start 3 m below the command
    (a 3 m step) settles within 0.3 m in 20 s without more than 30 % overshoot."""
    p = _calm(duration_s=30.0, roll_schedule=((0.0, 0.0),), altitude_cmd_m=3.0)
    run = simulate_vireo(p)
    h = run["alt_true"]
    assert h.max() < 3.0 * 1.3
    assert np.abs(h[run.t > 20.0] - 3.0).max() < 0.3


def test_vertical_dryden_filter_and_sequence() -> None:
    f, gw, c, qc, sc = dryden_vertical(15.4, 60.0, "light")
    assert sc["sigma_w"] == pytest.approx(0.1 * 15 * 0.514444) and sc["L_w"] == pytest.approx(60.0)
    pc = scipy.linalg.solve_continuous_lyapunov(f, -gw @ gw.T * qc)
    assert (c @ pc @ c.T)[0, 0] == pytest.approx(sc["sigma_w"] ** 2, rel=1e-9)
    p = VireoFlight(turbulence="light")
    g = dryden_vertical_gust(p, 92 * 3600, np.random.default_rng(3))
    # 1 h is ~900 correlation times L_w/V: sample std within 8 %
    assert g.std() == pytest.approx(sc["sigma_w"], rel=0.08)
    assert not dryden_vertical_gust(VireoFlight(turbulence="none"), 100, np.random.default_rng(3)).any()
    assert not dryden_vertical_gust(VireoFlight(vertical_gust=False), 100, np.random.default_rng(3)).any()


def test_symmetric_command_activity_in_light_turbulence() -> None:
    """The pitch loop works the symmetric command against the vertical gusts: on the
    straight legs of a 150 s light-turbulence flight std(delta_e command) is 0.65 deg
    (seed 4; the same flight in calm air 0.11 deg), altitude stays within 5 m (measured
    2.8 m) and airspeed within 2 m/s (0.6 m/s)."""
    light = simulate_vireo(VireoFlight(duration_s=150.0, seed=4, turbulence="light"))
    calm = simulate_vireo(VireoFlight(duration_s=150.0, seed=4, turbulence="none"))
    stds = []
    for run in (light, calm):
        s = run.signals
        de = np.degrees((s["elevon_left_cmd"] + s["elevon_right_cmd"]) / 2)
        stds.append(de[s["phase"] == 0].std())
    assert 0.3 < stds[0] < 1.5
    assert stds[1] < 0.25 and stds[0] > 3 * stds[1]
    s = light.signals
    assert np.abs(s["alt_true"]).max() < 5.0 and np.abs(s["u"]).max() < 2.0
    assert np.degrees(s["pitch_true"]).std() > 1.0  # the gusts do pitch it


def test_stuck_elevon_also_disturbs_pitch(right_m5_run: VireoRun) -> None:
    """Right elevon stuck at -5 deg in a level leg: the roll loop brings the healthy
    elevon to about the stuck one, so the surface elevator goes from the -1 deg trim to
    about -5 deg; the nose comes up and the aircraft settles slower (the trim speed of the
    new elevator, with the total-energy throttle) a few metres higher."""
    run = right_m5_run
    s = run.signals
    f = run.faults[0]
    pre = (run.t > f.t_start - 3) & (run.t < f.t_start)
    post = run.t > f.t_start + 10
    de = np.degrees((s["elevon_left_pos"] + s["elevon_right_pos"]) / 2)
    assert abs(de[pre].mean() + 1.0) < 1.0
    assert abs(de[post].mean() - f.magnitude) < 0.5
    assert s["u"][post].mean() < -1.5
    win = (run.t > f.t_start) & (run.t < f.t_start + 3)
    assert np.degrees(s["pitch_true"][win]).max() > np.degrees(s["pitch_true"][pre]).max() + 3.0
    assert np.abs(s["alt_true"]).max() < 20.0
