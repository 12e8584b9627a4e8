"""Tests of the air-data kinematic simulator (groundfdi/sim/airdata.py)."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from groundfdi.sim import T0_UNIX, load_scenarios, simulate
from groundfdi.sim import airdata as ad
from groundfdi.telemetry.encode import MavEmitter, TlogWriter

G = 9.80665
SCENARIOS = ("airdata_table1", "airdata_table2", "airdata_nominal", "airdata_reallife_table1")

QUIET = dict(sigma_accel=0.0, sigma_gyro=0.0, sigma_airspeed=0.0, sigma_vane=0.0,
             sigma_attitude=0.0, sigma_gps_vel=0.0, sigma_gps_pos=0.0)


def f_paper(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(12)-(17) typed from the paper (with the (13) erratum), independent of the module."""
    V, a, b, ph, th, _ = x
    Ax, Ay, Az, p, q, r = u
    return np.array([
        (Ax - G * math.sin(th)) * math.cos(a) * math.cos(b)
        + (Ay + G * math.sin(ph) * math.cos(th)) * math.sin(b)
        + (Az + G * math.cos(ph) * math.cos(th)) * math.sin(a) * math.cos(b),
        (-Ax * math.sin(a) + Az * math.cos(a) + G * math.cos(ph) * math.cos(th) * math.cos(a)
         + G * math.sin(th) * math.sin(a)) / (V * math.cos(b))
        + q - (p * math.cos(a) + r * math.sin(a)) * math.tan(b),
        (-(Ax - G * math.sin(th)) * math.cos(a) * math.sin(b)
         + (Ay + G * math.sin(ph) * math.cos(th)) * math.cos(b)
         - (Az + G * math.cos(ph) * math.cos(th)) * math.sin(a) * math.sin(b)) / V
        + p * math.sin(a) - r * math.cos(a),
        p + q * math.sin(ph) * math.tan(th) + r * math.cos(ph) * math.tan(th),
        q * math.cos(ph) - r * math.sin(ph),
        (q * math.sin(ph) + r * math.cos(ph)) / math.cos(th),
    ])


def read_log(path: Path) -> dict[str, np.ndarray]:
    """Decode the 100 Hz air-data messages with pymavlink (independent of our decoder)."""
    rows: dict[str, list[tuple[float, ...]]] = {
        "HIGHRES_IMU": [], "ATTITUDE": [], "AOA_SSA": [], "VFR_HUD": [], "HEARTBEAT": [],
        "GPS_RAW_INT": [], "GLOBAL_POSITION_INT": []}
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    first = None
    while (m := conn.recv_match()) is not None:
        tp = m.get_type()
        first = m._timestamp if first is None else first
        tr = m._timestamp - T0_UNIX
        if tp == "HIGHRES_IMU":
            rows[tp].append((tr, m.time_usec * 1e-6, m.xacc, m.yacc, m.zacc,
                             m.xgyro, m.ygyro, m.zgyro))
        elif tp == "ATTITUDE":
            rows[tp].append((tr, m.time_boot_ms * 1e-3, m.roll, m.pitch, m.yaw,
                             m.rollspeed, m.pitchspeed, m.yawspeed))
        elif tp == "AOA_SSA":
            rows[tp].append((tr, m.time_usec * 1e-6, math.radians(m.AOA), math.radians(m.SSA)))
        elif tp == "VFR_HUD":
            rows[tp].append((tr, m.airspeed))
        elif tp in rows:
            rows[tp].append((tr,))
    out = {k: np.array(v) for k, v in rows.items()}
    out["first"] = np.array([first])
    return out


def measurements(d: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, u_m (N,6), y_m (N,6)) from a decoded log."""
    t = d["HIGHRES_IMU"][:, 0]
    u = d["HIGHRES_IMU"][:, 2:8]
    y = np.column_stack([d["VFR_HUD"][:, 1], d["AOA_SSA"][:, 2:4], d["ATTITUDE"][:, 2:5]])
    return t, u, y


def write_flight(pr: ad.FlightParams, path: Path) -> list:
    with path.open("wb") as fh:
        return ad.fly(pr, MavEmitter(TlogWriter(fh), sysid=pr.sysid))


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("airdata")
    return {name: simulate(name, d / f"{name}.tlog")[0] for name in SCENARIOS}


# --------------------------------------------------------------------------- model
def test_specific_force_makes_model_exact() -> None:
    """specific_force inverts (12)-(14): the paper's equations give back Vdot, alphadot,
    betadot for random states, rates and derivatives."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        V = rng.uniform(30, 150)
        a, b = rng.uniform(-0.3, 0.3, 2)
        ph, th = rng.uniform(-1.0, 1.0), rng.uniform(-0.6, 0.6)
        p, q, r, vd, ad_, bd = rng.normal(0, 0.3, 6)
        acc = ad.specific_force(V, a, b, ph, th, p, q, r, vd, ad_, bd)
        xdot = f_paper(np.array([V, a, b, ph, th, 0.0]), np.r_[acc, p, q, r])
        np.testing.assert_allclose(xdot[:3], [vd, ad_, bd], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ad.kinematic_model(np.array([V, a, b, ph, th, 0.0]),
                                                      np.r_[acc, p, q, r]),
                                   xdot, rtol=1e-12, atol=1e-14)


def test_level_flight_and_turn_specific_force() -> None:
    """Sanity of signs: level unaccelerated flight reads A = -g along the vertical;
    a steady coordinated level turn reads a load factor 1/cos(phi)."""
    th = a = 0.05
    acc = ad.specific_force(90.0, a, 0.0, 0.0, th, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(acc, [G * math.sin(th), 0.0, -G * math.cos(th)], atol=1e-12)
    ph, V = math.radians(30), 90.0
    psidot = G * math.tan(ph) / V
    q, r = psidot * math.sin(ph), psidot * math.cos(ph)
    acc = ad.specific_force(V, 0.0, 0.0, ph, 0.0, 0.0, q, r, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(acc, [0.0, 0.0, -G / math.cos(ph)], atol=1e-12)


def test_truth_derivative_matches_numerical_derivative() -> None:
    """The recorded xdot is the derivative of the recorded trajectory (central
    differences, O(dt^2) error), so state and IMU inputs belong together."""
    fl = ad.sample(replace(ad.nominal_params(duration_s=60.0), **QUIET))
    num = np.gradient(fl.x_kin, fl.t, axis=0)[1:-1]
    err = np.abs(num - fl.xdot[1:-1]).max(axis=0)
    scale = np.abs(fl.xdot).max(axis=0)
    assert np.all(err < 2e-3 * scale + 1e-9), (err, scale)
    np.testing.assert_allclose(fl.xdot, ad.kinematic_model(fl.x_kin, fl.u), atol=1e-12)
    # the manoeuvres really excite every state
    assert np.ptp(fl.x[:, 0]) > 0.1 and np.ptp(fl.x[:, 1]) > 0.01
    assert np.ptp(fl.x[:, 2]) > 0.01 and np.ptp(fl.x[:, 3]) > 0.2


def test_integrating_logged_imu_reproduces_logged_state(tmp_path: Path) -> None:
    """Kinematic consistency through MAVLink: with noise off, RK4 of (12)-(17) driven by
    the decoded HIGHRES_IMU (linear between samples) from the first decoded measurement
    tracks the decoded V/alpha/beta/attitude for 60 s within 1e-3 m/s and 1e-4 rad
    (measured: 5e-5 m/s, 5e-6 rad; float32 fields)."""
    pr = replace(ad.nominal_params(duration_s=60.0), **QUIET, manoeuvres=(
        ad.Manoeuvre("aileron", 5.0), ad.Manoeuvre("elevator", 20.0),
        ad.Manoeuvre("rudder", 35.0), ad.Manoeuvre("aileron", 50.0, amplitude=-1.5)))
    log = tmp_path / "quiet.tlog"
    write_flight(pr, log)
    t, u, y = measurements(read_log(log))
    assert len(t) == 6001
    x = y[0].copy()
    err = np.zeros_like(y)
    for k in range(len(t) - 1):
        h, u0, u1 = t[k + 1] - t[k], u[k], u[k + 1]
        um = 0.5 * (u0 + u1)
        k1 = f_paper(x, u0)
        k2 = f_paper(x + h / 2 * k1, um)
        k3 = f_paper(x + h / 2 * k2, um)
        k4 = f_paper(x + h * k3, u1)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        err[k + 1] = x - y[k + 1]
    err[:, 5] = ad.wrap_pi(err[:, 5])
    assert np.abs(err[:, 0]).max() < 1e-3
    assert np.abs(err[:, 1:]).max() < 1e-4
    # and the input was not trivial: the trajectory moved far more than the error
    assert np.ptp(y[:, 3]) > 0.3 and np.ptp(y[:, 2]) > 0.02


def test_turbulence_breaks_the_model_only_through_air_data() -> None:
    pr = replace(ad.nominal_params(duration_s=60.0), **QUIET, turbulence_sigma=1.0)
    fl = ad.sample(pr)
    np.testing.assert_array_equal(fl.x[:, 3:], fl.x_kin[:, 3:])
    dv = fl.x[:, 0] - fl.x_kin[:, 0]
    assert 0.5 < dv.std() < 1.5  # longitudinal gust ~ sigma
    quiet = ad.sample(replace(pr, turbulence_sigma=0.0))
    np.testing.assert_allclose(quiet.x, quiet.x_kin, atol=1e-12)
    np.testing.assert_array_equal(quiet.u, fl.u)  # gusts do not touch the IMU


# --------------------------------------------------------------------------- noise, faults
def test_noise_levels_are_the_papers() -> None:
    """Per-sample noise std within 5 % of the paper's (n = 9001: 1 sigma ~ 0.75 %)."""
    pr = ad.nominal_params()
    fl = ad.sample(pr)
    want_y = [0.1, 0.0018, 0.0018, 0.0018, 0.0018, 0.0018]
    ey = fl.y_m - fl.x
    ey[:, 5] = ad.wrap_pi(ey[:, 5])
    np.testing.assert_allclose(ey.std(axis=0), want_y, rtol=0.05)
    np.testing.assert_allclose((fl.u_m - fl.u).std(axis=0), [0.001] * 3 + [1.8e-5] * 3,
                               rtol=0.05)


def test_fault_shapes() -> None:
    t = np.array([9.99, 10.0, 10.5, 19.99, 20.0, 30.0, 35.0, 50.25, 50.5])
    bias, drift, osc = ad.table1_faults()
    np.testing.assert_allclose(bias.value(t), [0, 2, 2, 2, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(drift.value(t), [0, 0, 0, 0, 0, 0, 0.05, 0, 0])
    np.testing.assert_allclose(osc.value(t)[-2:], [-2 * math.pi / 180 * math.sin(math.pi / 4),
                                                   -2 * math.pi / 180])
    # the paper's -2 pi sin(pi t)/180 referenced to absolute time is the same signal
    tt = np.linspace(50, 60, 101)[:-1]
    np.testing.assert_allclose(osc.value(tt), -2 * math.pi * np.sin(math.pi * tt) / 180,
                               atol=1e-12)
    open_ended = ad.SensorFault("aoa", "bias", 5.0, None, 0.1)
    np.testing.assert_allclose(open_ended.value(np.array([4.9, 5.0, 1e4])), [0, 0.1, 0.1])
    assert open_ended.truth().t_end is None
    assert {f.units for f in ad.table2_faults()} == {"m/s", "rad/s", "m/s^2", "rad"}
    t2 = {(f.sensor, f.kind, f.t_start): f for f in ad.table2_faults()}
    assert t2[("airspeed", "drift", 30.0)].value(np.array([35.0]))[0] == pytest.approx(-1.0)
    assert t2[("airspeed", "oscillatory", 10.0)].value(np.array([10.5]))[0] == pytest.approx(2)


def test_faults_present_in_decoded_log(logs: dict[str, Path]) -> None:
    """Table 1 in the log: decoded measurement minus the noise-free truth (same seed)
    shows the bias, the drift rate and the oscillation amplitude."""
    d = read_log(logs["airdata_table1"])
    t, _, y = measurements(d)
    fl = ad.sample(ad.table1_params())
    res = y[:, :3] - fl.x[:, :3]
    sig = np.array([0.1, 0.0018, 0.0018])

    def win(t0: float, t1: float) -> np.ndarray:
        return (t >= t0 + 0.1) & (t < t1 - 0.1)

    w = win(10, 20)
    n = w.sum()
    assert abs(res[w, 0].mean() - 2.0) < 4 * sig[0] / math.sqrt(n)
    assert abs(res[~win(9.8, 20.2), 0].mean()) < 4 * sig[0] / math.sqrt((~w).sum())
    w = win(30, 40)
    slope = np.polyfit(t[w] - 30.0, res[w, 1], 1)
    assert slope[0] == pytest.approx(0.01, abs=4 * sig[1] / (math.sqrt(w.sum()) * 2.9))
    assert abs(slope[1]) < 0.001
    w = win(50, 60)
    amp = np.linalg.lstsq(np.sin(np.pi * (t[w] - 50.0))[:, None], res[w, 2], rcond=None)[0][0]
    assert amp == pytest.approx(-2 * math.pi / 180, abs=4 * sig[2] * math.sqrt(2 / w.sum()))
    clean = ~(win(29.8, 40.2) | win(49.8, 60.2))
    assert np.abs(res[clean, 1:]).max() < 6 * sig[1]
    truth = json.loads(logs["airdata_table1"].with_name("airdata_table1.truth.json").read_text())
    got = {(f["fault"], f["sensor"], f["kind"], f["t_start"], f["t_end"]) for f in truth["faults"]}
    assert got == {("airspeed_sensor", "airspeed", "bias", 10.0, 20.0),
                   ("aoa_sensor", "aoa", "drift", 30.0, 40.0),
                   ("sideslip_sensor", "ssa", "oscillatory", 50.0, 60.0)}
    assert all(f["pipeline"] == "airdata" and f["detect_within_s"] > 0 for f in truth["faults"])


def test_reallife_vane_model() -> None:
    """(69)-(70): with noise off the vanes read offset + (1 + C) angle + lever-arm terms."""
    pr = replace(ad.reallife_table1_params(), **QUIET, faults=(), turbulence_sigma=0.0)
    fl = ad.sample(pr)
    vm = pr.vanes
    V, a, b = fl.x[:, 0], fl.x[:, 1], fl.x[:, 2]
    p, q, r = fl.u[:, 3], fl.u[:, 4], fl.u[:, 5]
    np.testing.assert_allclose(fl.y_m[:, 1], vm.c_alpha0 + (1 + vm.c_up) * a + vm.x_alpha * q / V)
    np.testing.assert_allclose(fl.y_m[:, 2], vm.c_beta0 + (1 + vm.c_si) * b - vm.x_beta * r / V
                               + vm.z_beta * p / V, atol=1e-15)
    assert np.abs(fl.y_m[:, 1] - a).min() > 0.005  # visibly different from (20)


# --------------------------------------------------------------------------- logs
def test_scenarios_registered_sizes_and_rates(logs: dict[str, Path]) -> None:
    assert set(SCENARIOS) <= set(load_scenarios())
    for name, log in logs.items():
        assert log.stat().st_size <= 2_000_000, name
        d = read_log(log)
        assert d["first"][0] == T0_UNIX
        dur = d["HIGHRES_IMU"][-1, 0]
        for tp in ("HIGHRES_IMU", "ATTITUDE", "AOA_SSA", "VFR_HUD"):
            assert len(d[tp]) == pytest.approx(100 * dur + 1, abs=1), (name, tp)
        assert len(d["HEARTBEAT"]) == pytest.approx(dur + 1, abs=1)
        assert len(d["GPS_RAW_INT"]) == pytest.approx(5 * dur + 1, abs=1)
        assert len(d["GLOBAL_POSITION_INT"]) == pytest.approx(10 * dur + 1, abs=1)
        # boot clock = record time + boot offset
        np.testing.assert_allclose(d["HIGHRES_IMU"][:, 1] - d["HIGHRES_IMU"][:, 0], 30.0,
                                   atol=1e-5)
    assert read_log(logs["airdata_nominal"])["VFR_HUD"][-1, 0] >= 85.0


def test_logs_are_deterministic(logs: dict[str, Path], tmp_path: Path) -> None:
    for name in ("airdata_table2", "airdata_reallife_table1"):
        again, truth = simulate(name, tmp_path / f"{name}.tlog")
        assert (hashlib.sha256(again.read_bytes()).digest()
                == hashlib.sha256(logs[name].read_bytes()).digest())
        assert truth.read_text() == logs[name].with_name(f"{name}.truth.json").read_text()
    other, _ = simulate("airdata_table2", tmp_path / "seed2.tlog", seed=2)
    assert other.read_bytes() != logs["airdata_table2"].read_bytes()


def test_fast_path_equals_log(logs: dict[str, Path]) -> None:
    """sample() returns the very draws that fly() emits (up to float32 fields)."""
    t, u, y = measurements(read_log(logs["airdata_table2"]))
    fl = ad.sample(ad.table2_params())
    np.testing.assert_allclose(t, fl.t, atol=1e-6)
    np.testing.assert_allclose(u, fl.u_m, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(y, fl.y_m, rtol=1e-6, atol=1e-6)
    sig = fl.signals()
    np.testing.assert_array_equal(sig["airspeed"], fl.y_m[:, 0])
    np.testing.assert_array_equal(sig["az"], fl.u_m[:, 2])
    from groundfdi.atmosphere import isa_density

    assert sig["rho"][-1] == pytest.approx(isa_density(fl.alt[-1]), rel=1e-12)


def test_long_flight_stays_sane() -> None:
    """A long fault-free flight (here 10 min of the hour preset) with turbulence,
    racetrack and altitude hold stays in the envelope; emission works."""
    pr = ad.long_flight_params(duration_s=600.0, seed=5)
    fl = ad.sample(pr)
    assert np.ptp(fl.alt) < 60.0
    assert 80.0 < fl.x[:, 0].min() and fl.x[:, 0].max() < 100.0
    assert np.abs(fl.x[:, 3]).max() < math.radians(35)
    assert np.ptp(np.unwrap(fl.x[:, 5])) > math.pi * 0.9  # it turned around
    assert np.abs(fl.u[:, 2]).max() < 2 * G
    assert not pr.faults and not np.any(fl.f)
    nbytes = 0

    def sink(_t: float, data: bytes) -> None:
        nonlocal nbytes
        nbytes += len(data)

    ad.emit(ad.sample(replace(pr, duration_s=20.0)), MavEmitter(sink))
    assert 300_000 < nbytes < 500_000


def test_vane_lever_arm_sign_is_physical() -> None:
    """REALLIFE_VANES says 'nose boom 7 m ahead': the flow at r_v = (7, 0, 0), v + w x r_v,
    gives the same alpha/beta to first order as the x_alpha, x_beta terms of (69)-(70)."""
    V, a, b = 90.0, 0.05, 0.01
    p, q, r = 0.02, 0.03, -0.02
    vel = V * np.array([math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b)])
    vel_vane = vel + np.cross([p, q, r], [7.0, 0.0, 0.0])
    a_v = math.atan2(vel_vane[2], vel_vane[0])
    b_v = math.asin(vel_vane[1] / np.linalg.norm(vel_vane))
    vm = ad.REALLIFE_VANES
    assert a_v - a == pytest.approx(vm.x_alpha * q / V, rel=0.02)
    assert b_v - b == pytest.approx(-vm.x_beta * r / V, rel=0.02)


def test_emission_does_not_depend_on_chunking() -> None:
    fl = ad.sample(replace(ad.table2_params(), duration_s=5.0))
    out: list[bytes] = []
    for chunk in (6000, 77):
        buf: list[bytes] = []
        ad.emit(fl, MavEmitter(lambda t, d, buf=buf: buf.append(d)), chunk=chunk)
        out.append(b"".join(buf))
    assert out[0] == out[1]


def test_logs_fly_the_citation_sysid(logs: dict[str, Path]) -> None:
    """configs/monitor.toml maps the logs' system id to the citation profile."""
    from groundfdi.profile import load_monitor_config

    conn = mavutil.mavlink_connection(str(logs["airdata_nominal"]))
    sysids = {conn.recv_match().get_srcSystem() for _ in range(50)}
    assert sysids == {ad.FlightParams().sysid}
    cfg = load_monitor_config(Path(__file__).parents[1] / "configs" / "monitor.toml")
    assert cfg.profile_for(ad.FlightParams().sysid)[0] == "citation"
    truth = json.loads(logs["airdata_table2"].with_name("airdata_table2.truth.json").read_text())
    assert {f["sysid"] for f in truth["faults"]} == {ad.FlightParams().sysid}
