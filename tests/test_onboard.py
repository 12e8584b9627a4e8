"""Onboard logs (.bin DataFlash, .ulg ULog): the readers give the MAVLink decoder's signals and time
base, the format comes from the content, rates are thinned to the pipelines' design, and bad
input is one line, never a traceback or a false alarm."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from groundfdi.errors import NoRecordsError, SourceError
from groundfdi.profile import load_profile
from groundfdi.replay import replay
from groundfdi.signals import SIGNALS
from groundfdi.sim.onboard_logs import tlog_to_onboard
from groundfdi.telemetry.decode import Decoder
from groundfdi.telemetry.mapping import ServoMap, TelemetryMap
from groundfdi.telemetry.onboard import Decimator, open_onboard, sniff
from groundfdi.telemetry.tlog import read_tlog, tlog_records

LOGS = Path(__file__).resolve().parent.parent / "replay_logs"
KINDS = {"dataflash": ".bin", "ulog": ".ulg"}
WHOLE = dict.fromkeys(SIGNALS, 1000.0)  # design rates that thin nothing


def cut_tlog(src: Path, dst: Path, seconds: float) -> Path:
    recs = tlog_records(src)
    t0 = recs[0][0]
    dst.write_bytes(b"".join(struct.pack(">Q", int(round(t * 1e6))) + f for t, f in recs if t - t0 <= seconds))
    return dst


def by_signal(samples) -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {}
    for t, _src, updates in samples:
        for s, v in updates:
            out.setdefault(s, []).append((t, v))
    return out


def decoded(tlog: Path, tm: TelemetryMap) -> dict[str, list[tuple[float, float]]]:
    """What the MAVLink decoder makes of the same messages (the reference)."""
    dec = Decoder(tm)
    out: dict[str, list[tuple[float, float]]] = {}
    for recv_t, msg in read_tlog(tlog):
        r = dec.decode(msg, recv_t)
        if r is not None:
            for s, v in r[1]:
                out.setdefault(s, []).append((r[0], v))
    return out


@pytest.fixture(scope="module")
def short_flights(tmp_path_factory):
    """15 s of three replay_logs flights, as tlog, .bin and .ulg."""
    d = tmp_path_factory.mktemp("onboard")
    out = {}
    for name, profile in (("banshee_step", "banshee"), ("airdata_table2", "citation"),
                          ("vireo_left_stuck_turn", "vireo")):
        tl = cut_tlog(LOGS / f"{name}.tlog", d / f"{name}.tlog", 15.0)
        prof = load_profile(profile)
        sysid = {"banshee": 1, "citation": 2, "vireo": 3}[profile]
        files = {k: tlog_to_onboard(tl, d / f"{name}{suf}", k, sysid, prof.telemetry.airspeed_kind)
                 for k, suf in KINDS.items()}
        out[name] = (tl, prof, files)
    return out


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("name", ["banshee_step", "airdata_table2", "vireo_left_stuck_turn"])
def test_reader_gives_the_mavlink_decoders_signals(short_flights, name, kind):
    tl, prof, files = short_flights[name]
    tm = prof.telemetry
    ref = decoded(tl, tm)
    log = open_onboard(files[kind], kind, lambda _log: (tm, WHOLE))
    got = by_signal(log.samples)
    compared = 0
    for sig in ("airspeed", "groundspeed", "course", "lat", "lon", "alt", "rho", "roll", "pitch", "yaw", "p", "q",
                "r", "ax", "ay", "az", "gyro_x", "engine_speed", "aoa", "ssa", "elevon_left", "elevon_right", "vn"):
        if sig not in ref:
            continue
        assert sig in got, sig
        a, b = np.array(ref[sig]), np.array(got[sig])
        # the same samples on the same boot clock (untimed VFR_HUD / RPM: the decoder's tracked offset
        # vs the record's, < 10 ms); the decoder may take one first sample from a fallback source
        # (SCALED_PRESSURE before the first VFR_HUD) that the onboard table does not list
        j = np.clip(np.searchsorted(b[:, 0], a[:, 0]), 1, len(b) - 1)
        j = np.where(np.abs(b[j - 1, 0] - a[:, 0]) < np.abs(b[j, 0] - a[:, 0]), j - 1, j)
        near = np.abs(b[j, 0] - a[:, 0]) < 0.01
        assert near.sum() >= len(a) - 1 and abs(len(a) - len(b)) <= 1, sig
        a, b = a[near], b[j[near]]
        tol = 1e-6 if sig in ("lat", "lon") else 2e-3 * max(1.0, float(np.max(np.abs(a[:, 1]))))
        d = np.abs(a[:, 1] - b[:, 1])
        if sig == "yaw":  # 0..2 pi in ATT, -pi..pi from a quaternion: the same angle
            d = np.minimum(d, 2 * math.pi - d)
        assert np.max(d) < tol, sig
        compared += 1
    assert compared >= 8
    assert log.fed and all(v for v in log.fed.values())


def test_format_is_chosen_by_content_not_extension(short_flights, tmp_path):
    tl, _prof, files = short_flights["vireo_left_stuck_turn"]
    renamed = tmp_path / "flight.tlog"
    renamed.write_bytes(files["ulog"].read_bytes())
    assert sniff(renamed) == "ulog" and sniff(files["dataflash"]) == "dataflash"
    not_onboard = tmp_path / "flight.bin"
    not_onboard.write_bytes(tl.read_bytes())
    assert sniff(not_onboard) is None
    a = replay(renamed, airframe="vireo").report
    b = replay(not_onboard, airframe="vireo").report  # a tlog named .bin is read as a tlog
    assert a["onboard"]["format"] == "ULog" and "onboard" not in b


def test_decimator_thins_to_the_design_rate_and_keeps_a_stream_at_it():
    rng = np.random.default_rng(3)
    dec = Decimator({"IMU": 100.0})
    # (a logger's timestamps jitter about its loop clock, they do not random-walk)
    t400 = np.arange(4000) * 0.0025 + rng.normal(0, 2e-4, 4000)
    kept = [t for t in t400 if dec.keep("IMU", float(t))]
    rate = (len(kept) - 1) / (kept[-1] - kept[0])
    assert abs(rate - 100.0) < 1.0
    dec = Decimator({"IMU": 100.0})
    t100 = np.arange(1000) * 0.01 + rng.normal(0, 1e-3, 1000)
    assert all(dec.keep("IMU", float(t)) for t in t100)
    assert Decimator({}).keep("GPS", 1.0) and Decimator({}).keep("GPS", 1.0001)


def test_a_fast_onboard_imu_reaches_the_airdata_pipeline_at_its_design_rate(short_flights, tmp_path):
    """IMU records at 400 Hz (each sample of the 100 Hz flight logged four times, 2.5 ms apart):
    the airdata pipeline still steps at 100 Hz."""
    tl, prof, files = short_flights["airdata_table2"]
    from groundfdi.sim.onboard_logs import DataFlashWriter

    w = DataFlashWriter()
    w.add_format("IMU", "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    for i in range(4000):
        w.write("IMU", 1e6 + i * 2500.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, -9.8)
    p = tmp_path / "fast.bin"
    p.write_bytes(bytes(w.out))
    ac_rates = replay(p, airframe="citation").report["aircraft"][0]["link"]["rates_hz"]
    assert 95.0 <= ac_rates["IMU"] <= 125.0


def test_servo_parameters_fill_a_map_the_profile_leaves_open(short_flights, tmp_path):
    tl, prof, _ = short_flights["vireo_left_stuck_turn"]
    params = {"SERVO1_FUNCTION": 77, "SERVO1_TRIM": 1520, "SERVO2_FUNCTION": 78, "SERVO2_REVERSED": 1}
    p = tlog_to_onboard(tl, tmp_path / "params.bin", "dataflash", 3, "IAS", params=params)
    log = open_onboard(p, "dataflash", lambda _log: (TelemetryMap(), WHOLE))
    got = by_signal(log.samples)
    ref = decoded(tl, TelemetryMap(elevon_left=ServoMap(channel=1, trim_us=1520.0),
                                   elevon_right=ServoMap(channel=2, sign=-1)))
    for sig in ("elevon_left", "elevon_right"):
        assert np.allclose(np.array(got[sig])[:, 1], np.array(ref[sig])[:, 1], atol=1e-9), sig
    assert set(log.params_used) == {"SERVO1_FUNCTION", "SERVO1_TRIM", "SERVO2_FUNCTION", "SERVO2_REVERSED"}
    # a throttle channel's range: 0..100 % over SERVOn_MIN..MAX (a log without CTUN, whose ThO comes first)
    tl2 = tmp_path / "rcou_only.bin"
    from groundfdi.sim.onboard_logs import DataFlashWriter

    w = DataFlashWriter()
    w.add_format("PARM", "QNf", "TimeUS,Name,Value")
    w.add_format("RCOU", "QHHHH", "TimeUS,C1,C2,C3,C4")
    for name, v in (("SERVO3_FUNCTION", 70), ("SERVO3_MIN", 1100), ("SERVO3_MAX", 1900)):
        w.write("PARM", 1e6, name, v)
    for i in range(10):
        w.write("RCOU", 1e6 + i * 1e4, 1500, 1500, 1100 + 80 * i, 0)
    tl2.write_bytes(bytes(w.out))
    log = open_onboard(tl2, "dataflash", lambda _log: (TelemetryMap(), WHOLE))
    thr = [v for _t, v in by_signal(log.samples)["throttle"]]
    assert thr == pytest.approx([0.1 * i for i in range(10)]) and "SERVO3_MAX" in log.params_used
    # the profile's own map wins over the log's parameters
    log = open_onboard(p, "dataflash", lambda _log: (prof.telemetry, {}))
    list(log.samples)
    assert not log.params_used


def test_the_report_says_format_and_sources(short_flights):
    _tl, _prof, files = short_flights["banshee_step"]
    rep = replay(files["dataflash"]).report
    ob = rep["onboard"]
    assert ob["format"] == "DataFlash" and ob["autopilot"] == "ArduPilot" and ob["mav_type"] == "FIXED_WING"
    assert ob["signals"]["airspeed"] == "ARSP.Airspeed" and ob["signals"]["roll"] == "ATT.Roll"
    assert rep["aircraft"][0]["airframe"] == "banshee"  # sysid 1 from SYSID_THISMAV, monitor.toml's [aircraft.1]


# ------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("kind", list(KINDS))
def test_truncated_and_corrupted_logs_replay_without_false_alarm(short_flights, tmp_path, kind):
    _tl, _prof, files = short_flights["banshee_step"]
    data = files[kind].read_bytes()
    cut = tmp_path / f"cut{KINDS[kind]}"
    cut.write_bytes(data[: len(data) * 2 // 3 + 5])  # mid-record
    rep = replay(cut).report
    assert rep["messages"] > 0 and not [e for e in rep["aircraft"][0]["events"] if e["severity"] != "info"]
    bad = bytearray(data)
    rng = np.random.default_rng(7)
    for i in rng.integers(2000, len(data), 40):
        bad[i] ^= 0xFF
    p = tmp_path / f"bad{KINDS[kind]}"
    p.write_bytes(bytes(bad))
    try:
        rep = replay(p).report
    except SourceError as e:  # too damaged to open: one line naming the file
        assert str(p) in str(e) and "\n" not in str(e)
    else:
        assert not [e for e in rep["aircraft"][0]["events"] if e["fault"] in ("airspeed_sensor", "gps", "propulsion")]


@pytest.mark.parametrize("head", [b"ULog\x01\x12\x35", b"\xa3\x95\x80"])
def test_a_header_and_nothing_else_is_one_line(tmp_path, head):
    p = tmp_path / "x.bin"
    p.write_bytes(head + b"\x00" * 9)
    with pytest.raises((SourceError, NoRecordsError)) as e:
        replay(p, airframe="banshee")
    assert str(p) in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_multirotor_log_is_not_diagnosed(short_flights, tmp_path, kind):
    tl, _prof, _ = short_flights["banshee_step"]
    params = {"MAV_TYPE": 2} if kind == "ulog" else None  # PX4: MAV_TYPE_QUADROTOR; ArduPilot: the banner
    p = tlog_to_onboard(tl, tmp_path / f"copter{KINDS[kind]}", kind, 1, params=params, banner="ArduCopter V4.5.7")
    rep = replay(p).report
    assert rep["aircraft"] == [] and rep["warnings"] == ["sys1 is a quadrotor: not diagnosed"]


def test_a_log_without_the_needed_sensors_raises_nothing(tmp_path):
    from groundfdi.sim.onboard_logs import DataFlashWriter

    w = DataFlashWriter()
    w.add_format("GPS", "QBBLLefff", "TimeUS,I,Status,Lat,Lng,Alt,Spd,GCrs,VZ")
    for i in range(600):
        w.write("GPS", 1e6 + i * 2e5, 0, 3, 47.0, 8.0, 500.0, 20.0, 90.0, 0.0)
    p = tmp_path / "gps_only.bin"
    p.write_bytes(bytes(w.out))
    rep = replay(p, airframe="banshee").report
    evs = rep["aircraft"][0]["events"]
    assert evs and all(e["severity"] == "info" for e in evs)  # "signal missing", never a fault
    w = DataFlashWriter()
    w.add_format("ZZZZ", "Qf", "TimeUS,Foo")
    w.write("ZZZZ", 1e6, 1.0)
    p.write_bytes(bytes(w.out))
    with pytest.raises(NoRecordsError, match="no samples groundfdi reads"):
        replay(p, airframe="banshee")


def test_the_same_flight_gives_the_same_alarms_in_three_formats(short_flights):
    """The first 15 s of replay_logs' air-data flight (three faults from 10 s) as .tlog, .bin and
    .ulg: the same alarms, each within 0.1 s of the tlog's (detection windows of 3 to 6 s in its truth file)."""
    tl, _prof, files = short_flights["airdata_table2"]
    runs = {k: [(e["fault"], e["state"], e["t"]) for e in replay(p).events if e["severity"] != "info"]
            for k, p in (("tlog", tl), *files.items())}
    ref = runs["tlog"]
    assert {f for f, s, _ in ref if s == "raised"} == {"airspeed_sensor", "aoa_sensor", "sideslip_sensor"}
    for kind in KINDS:
        assert [(f, s) for f, s, _ in runs[kind]] == [(f, s) for f, s, _ in ref], kind
        assert max(abs(a[2] - b[2]) for a, b in zip(runs[kind], ref, strict=True)) < 0.1, kind


def test_both_tables_are_in_the_docs():
    from groundfdi.telemetry import dataflash, ulog

    doc = (Path(__file__).resolve().parent.parent / "docs" / "telemetry.md").read_text()
    for msg, rows in dataflash.TABLE.items():
        for _sig, fld, _k, _o in rows:
            assert f"{msg}." in doc and fld in doc, (msg, fld)
    for topic, rows in ulog.TABLE.items():
        assert topic in doc, topic
        for _sig, fld, _k, _o in rows:
            assert fld.split("[")[0] in doc, (topic, fld)


def test_calibration_reads_an_onboard_log_as_the_tlog(short_flights):
    """``calibrate``'s driver: the airdata pipeline's recorded series from the .bin equal the tlog's."""
    from groundfdi.calibrate.driver import record_log

    tl, prof, files = short_flights["airdata_table2"]
    ref = record_log(tl, prof).series["airdata"]
    got = record_log(files["dataflash"], prof).series["airdata"]
    assert ref["t"].size > 500 and abs(ref["t"].size - got["t"].size) <= 1
    n = min(ref["t"].size, got["t"].size)
    for k in ("C_V", "C_alpha", "C_beta"):
        a, b = ref[k][:n], got[k][:n]
        ok = ~np.isnan(a)
        assert ok.sum() > 100 and np.allclose(a[ok], b[ok], rtol=0.05, atol=0.05), k


def test_decimator_mask_is_keep_on_an_array():
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0.0, 20.0, 3000))
    a, b = Decimator({"X": 30.0}), Decimator({"X": 30.0})
    assert np.array_equal(a.mask("X", t), [b.keep("X", float(x)) for x in t]) and a.dropped == b.dropped > 0


def test_logged_airspeed_and_servo_parameters_are_reported(short_flights, tmp_path):
    tl, _prof, _ = short_flights["banshee_step"]
    p = tlog_to_onboard(tl, tmp_path / "p.bin", "dataflash", 1, params={"ARSPD_RATIO": 1.87, "SERVO3_TRIM": 1100})
    ob = replay(p).report["onboard"]
    assert ob["params_logged"]["ARSPD_RATIO"] == pytest.approx(1.87, rel=1e-6)
    assert ob["params_logged"]["SERVO3_TRIM"] == 1100 and "ARSPD_RATIO" not in ob["params_used"]


def test_newer_px4_fields_are_read(tmp_path):
    """PX4 v1.14 names: sensor_gps-style latitude_deg / altitude_msl_m, rpm_estimate, and the roll
    command only as the setpoint quaternion q_d."""
    from scipy.spatial.transform import Rotation

    from groundfdi.sim.onboard_logs import ULogWriter

    w = ULogWriter(1_000_000)
    w.add_topic("vehicle_gps_position", [("double", "latitude_deg"), ("double", "longitude_deg"),
                                         ("double", "altitude_msl_m"), ("float", "vel_m_s"), ("float", "cog_rad"),
                                         ("uint8_t", "fix_type")])
    w.add_topic("rpm", [("float", "rpm_estimate")])
    w.add_topic("vehicle_attitude_setpoint", [("float[4]", "q_d")])
    x, y, z, qw = Rotation.from_euler("ZYX", [0.3, 0.05, 0.4]).as_quat()
    for i in range(20):
        us = 1e6 + i * 1e5
        w.write("vehicle_gps_position", us, 47.1, 8.2, 512.5, 21.0, 1.5, 3)
        w.write("rpm", us, 6000.0)
        w.write("vehicle_attitude_setpoint", us, qw, x, y, z)
    p = tmp_path / "v114.ulg"
    p.write_bytes(w.getvalue())
    got = by_signal(open_onboard(p, "ulog", lambda _log: (TelemetryMap(), WHOLE)).samples)
    assert got["lat"][0][1] == pytest.approx(47.1) and got["lon"][0][1] == pytest.approx(8.2)
    assert got["alt"][0][1] == pytest.approx(512.5) and got["engine_speed"][0][1] == pytest.approx(100.0)
    assert got["roll_cmd"][0][1] == pytest.approx(0.4, abs=1e-6) and len(got["roll_cmd"]) == 20
