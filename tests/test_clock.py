"""Time from MAVLink's semantics (telemetry.clock): wild timestamps, clock steps, GPS time of 0,
reboots. Unit cases on ``BootClock``, then whole-log cases on the simulated pitot-step flight
(banshee_step: fault at 150 s, alarm about 5 s later), each compared with the same flight clean."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import pytest
from logtools import rewrite_tlog, tlog_records

from groundfdi.aircraft import Aircraft
from groundfdi.replay import replay
from groundfdi.telemetry.clock import DROP, OK, REBOOT, UNTIMED_SLACK_S, BootClock, boot_time

LOGS = Path(__file__).resolve().parent.parent / "replay_logs"
STEP = LOGS / "banshee_step.tlog"
DETECTION_WINDOW_S = 10.0  # the airspeed GLRT window (20 blocks of 0.48 s) rounded up
HOUR = 3600.0


# ---------------------------------------------------------------- BootClock
def _feed(c: BootClock, t: float, recv: float, mtype: str = "ATTITUDE") -> str:
    return c.timed(mtype, t, recv)


def test_untimed_frames_of_a_burst_keep_their_place_between_the_timed_ones() -> None:
    """25 Hz ATTITUDE (timed) and VFR_HUD (untimed) alternating; from 2 s on they arrive in bursts
    of 0.3 s sharing one receive time (a stalled sender or receiver). Each VFR_HUD is stamped
    within one interval of when it was sent, not at the burst's receive time."""
    c = BootClock()
    dt = 0.04
    errors = []
    for i in range(150):
        t = 100.0 + i * dt
        sent = 1000.0 + i * dt
        recv = sent if i < 50 else 1000.0 + (math.floor((i * dt) / 0.3) + 1) * 0.3 + 0.01
        assert c.timed("ATTITUDE", t, recv) == OK
        u = c.untimed(recv)
        assert u is not None
        errors.append(u - t)
    assert max(abs(e) for e in errors[:50]) < 1e-6
    assert max(errors[50:]) <= dt + UNTIMED_SLACK_S + 1e-9 and min(errors[50:]) >= 0.0  # uncapped: 0.3 s late
    assert max(errors[50:]) > 0.5 * dt  # the cap is what bounds them (the bursts do delay them)


def test_untimed_times_of_one_type_never_go_back_in_a_burst() -> None:
    """10 Hz ATTITUDE (timed) and 25 Hz VFR_HUD (untimed); from 5 s on the frames arrive in
    bursts of 90 ms sharing one receive time. Between two VFR_HUD of one burst the timed frames
    move the offset (latency can only add, and the offset follows it slowly), so the second was
    stamped a few microseconds before the first: the airspeed pipeline reads time going back
    as a restart of its tests. Per type the times must not go back."""
    c = BootClock()
    frames = sorted([(i * 0.1, "ATTITUDE") for i in range(200)] + [(i * 0.04 + 0.001, "VFR_HUD") for i in range(500)])
    stamps: list[float] = []
    for t, mtype in frames:
        recv = 1000.0 + (t if t < 5.0 else math.ceil(t / 0.09) * 0.09)
        if mtype == "ATTITUDE":
            assert c.timed(mtype, 100.0 + t, recv) == OK
        else:
            u = c.untimed(recv, mtype)
            assert u is not None
            stamps.append(u)
    assert min(b - a for a, b in zip(stamps, stamps[1:], strict=False)) >= 0.0
    sent = [100.0 + t for t, m in frames if m == "VFR_HUD"]
    assert max(abs(u - s) for u, s in zip(stamps, sent, strict=True)) < 0.1


def test_untimed_frames_keep_their_senders_cadence_under_receive_jitter() -> None:
    """Receive latency wandering over 0-90 ms (a radio, a busy receiver) from 20 s on: the 25 Hz
    VFR_HUD are placed on their cadence within 25 ms of when they were sent (their receive time
    is up to 90 ms late); with a fifth of them lost the error stays within the jitter."""
    for loss, bound in ((0.0, 0.025), (0.2, 0.091)):
        r = random.Random(1)
        c = BootClock()
        frames = sorted([(i * 0.1, "ATTITUDE") for i in range(1500)]
                        + [(i * 0.04 + 0.013, "VFR_HUD") for i in range(3750)])
        lag, prev, err, late = 0.0, 0.0, [], []
        for t, mtype in frames:
            if t > 20.0:
                lag = min(0.09, max(0.0, lag + r.gauss(0.0, 0.015)))
            recv = prev = max(prev, 1000.0 + t + lag)
            if mtype == "ATTITUDE":
                c.timed(mtype, 100.0 + t, recv)
            elif r.random() >= loss:
                u = c.untimed(recv, mtype)
                assert u is not None
                if t > 30.0:
                    err.append(u - (100.0 + t))
                    late.append(recv - 1000.0 - t)
        assert max(late) > 0.08  # the receive times were that late
        assert max(abs(e) for e in err) < bound, loss
        assert abs(sum(err) / len(err)) < 0.2 * sum(late) / len(late)  # and not biased late


def _demo_alarms(sysid: int, recv: Any, until: float, tmp_path: Path) -> list[tuple[str, float]]:
    """A demo aircraft's flight (its first ``until`` seconds) as received at ``recv(t)`` (t:
    seconds from its first frame), replayed: its raised warning and critical alarms (fault,
    boot time)."""
    from groundfdi.monitor.demo import render_demo_aircraft
    from groundfdi.telemetry.encode import TlogWriter

    recs = render_demo_aircraft(sysid, 60.0)
    t0 = recs[0][0]
    log = tmp_path / f"sys{sysid}.tlog"
    with open(log, "wb") as f:
        w = TlogWriter(f)
        for t, frame in recs:
            if t - t0 > until:
                break
            w(1.7e9 + recv(t - t0), frame)
    return [(e["fault"], e["time_boot_s"]) for e in replay(log).events
            if e["state"] == "raised" and e["severity"] in ("warning", "critical")]


def _wandering_latency(seed: int) -> Any:
    r = random.Random(seed)
    state = {"lag": 0.0, "prev": -1.0}

    def recv(t: float) -> float:
        state["lag"] = min(0.09, max(0.0, state["lag"] + r.gauss(0.0, 0.015)))
        state["prev"] = max(state["prev"], t + state["lag"])
        return state["prev"]
    return recv


@pytest.mark.parametrize(("sysid", "recv", "until", "sample_s"), [
    (1, lambda t: math.ceil(t / 0.09) * 0.09, 110.0, 0.04),  # the Banshee's pitot clog, 90 ms bursts
    (2, _wandering_latency(0), 68.0, 0.02),  # the air-data aircraft's +2 m/s bias, latency 0-90 ms
])
def test_the_demo_alarms_do_not_depend_on_when_the_frames_were_read(
        sysid: int, recv: Any, until: float, sample_s: float, tmp_path: Path) -> None:
    """A demo aircraft received as a busy monitor receives it: the same alarms as received on
    time, at the same times (+-1 sample). Before: with time going back by microseconds in the
    bursts the Banshee's clog was never raised, and with the latency's wander the air-data
    bias was raised 3.0 s after its onset instead of 0.5 s (the kind not yet known)."""
    on_time = _demo_alarms(sysid, lambda t: t, until, tmp_path)
    got = _demo_alarms(sysid, recv, until, tmp_path)
    assert on_time, "the demo's fault is raised when the frames come on time"
    assert [f for f, _ in got] == [f for f, _ in on_time]
    for (_, a), (_, b) in zip(got, on_time, strict=True):
        assert a == pytest.approx(b, abs=sample_s + 0.005)


def test_one_wild_timed_sample_changes_nothing() -> None:
    c = BootClock()
    for i in range(10):
        assert _feed(c, 100 + 0.1 * i, 1000 + 0.1 * i) == OK
    off, last = c.offset, c.last_boot
    assert _feed(c, 100.95 - 10 * HOUR, 1000.95) == DROP  # 10 h early: held, not a reboot
    assert _feed(c, 101.0 + 10 * HOUR, 1001.0) == DROP  # 10 h late: held, not a jump
    assert _feed(c, 101.1, 1001.1) == OK
    assert c.offset == pytest.approx(off) and c.last_boot == pytest.approx(101.1) and last < c.last_boot
    assert c.untimed(1001.15) == pytest.approx(101.15)


def test_reboot_needs_agreeing_samples_of_two_types() -> None:
    c = BootClock()
    for i in range(10):
        _feed(c, 500 + 0.1 * i, 1000 + 0.1 * i)
    assert _feed(c, 0.5, 1001.0, "ATTITUDE") == DROP
    assert _feed(c, 0.55, 1001.05, "ATTITUDE") == DROP  # one type only, two samples
    assert _feed(c, 0.6, 1001.1, "GLOBAL_POSITION_INT") == REBOOT
    assert c.last_boot == pytest.approx(0.6) and c.offset == pytest.approx(1000.5)


def test_receive_clock_step_is_rebased_without_a_reboot() -> None:
    c = BootClock()
    for i in range(10):
        _feed(c, 100 + 0.1 * i, 1000 + 0.1 * i)
    step = 10 * HOUR
    # the boot clock goes on; the receive clock leapt: samples are good, untimed ones wait
    assert _feed(c, 101.0, 1001.0 + step) == OK
    assert c.untimed(1001.02 + step) is None
    assert _feed(c, 101.04, 1001.04 + step, "GLOBAL_POSITION_INT") == OK
    assert _feed(c, 101.08, 1001.08 + step) == OK
    assert c.counters.steps == 1
    assert c.untimed(1001.1 + step) == pytest.approx(101.1)


def test_gps_time_is_never_the_boot_clock() -> None:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    mav = mavlink2.MAVLink(None)
    gps = mav.gps_raw_int_encode(0, 3, 0, 0, 0, 0, 0, 0, 0, 10)  # ArduPilot before a fix
    assert boot_time(gps) is None
    gps.time_usec = 1_700_000_000_000_000  # UNIX µs after a fix
    assert boot_time(gps) is None
    assert boot_time(mav.attitude_encode(12_345, 0, 0, 0, 0, 0, 0)) == pytest.approx(12.345)
    assert boot_time(mav.highres_imu_encode(7_000_000, *[0.0] * 13, 0)) == pytest.approx(7.0)
    assert boot_time(mav.highres_imu_encode(0, *[0.0] * 13, 0)) is None


# ---------------------------------------------------------------- whole logs
def _fault(res: Any) -> list[dict[str, Any]]:
    return [e for e in res.events if e["pipeline"] == "airspeed" and e["severity"] == "critical"
            and e["state"] == "raised"]


@pytest.fixture(scope="module")
def clean() -> Any:
    return replay(STEP)


def _first_raise(res: Any) -> float:
    ev = _fault(res)
    assert ev, "no airspeed alarm"
    return ev[0]["time_boot_s"]


def test_gps_time_zero_before_a_fix_is_not_a_reboot(clean: Any, tmp_path: Path) -> None:
    """ArduPilot: GPS_RAW_INT.time_usec = 0 until a fix (the first 60 s here)."""
    t0 = tlog_records(STEP)[0][0]

    def zero(ts: float, m: Any) -> Any:
        if m.get_type() == "GPS_RAW_INT" and ts - t0 < 60.0:
            m.time_usec = 0
            return [(ts, m)]
        return None

    res = replay(rewrite_tlog(STEP, tmp_path / "gps0.tlog", zero))
    assert res.report["aircraft"][0]["link"]["reboots"] == 0
    assert not [e for e in res.events if e["fault"] == "vehicle_reboot"]
    strip = [(e["fault"], e["state"]) for e in res.events]
    assert strip == [(e["fault"], e["state"]) for e in clean.events]
    assert _first_raise(res) == pytest.approx(_first_raise(clean), abs=0.05)  # one 25 Hz sample


def test_one_record_ten_hours_early_blinds_nothing(clean: Any, tmp_path: Path) -> None:
    t0 = tlog_records(STEP)[0][0]
    done = [False]

    def early(ts: float, m: Any) -> Any:
        if not done[0] and m.get_type() == "ATTITUDE" and ts - t0 > 100.0:
            done[0] = True
            return [(ts - 10 * HOUR, m)]
        return None

    res = replay(rewrite_tlog(STEP, tmp_path / "early.tlog", early))
    info = [e for e in res.events if e["fault"] in ("signal_missing", "inputs_stale")]
    assert not info
    assert _first_raise(res) == pytest.approx(_first_raise(clean), abs=0.05)


@pytest.mark.parametrize("step", [60.0, HOUR, 10 * HOUR, -HOUR])
def test_record_clock_step_does_not_delay_the_alarm(clean: Any, tmp_path: Path, step: float) -> None:
    t0 = tlog_records(STEP)[0][0]

    def shift(ts: float, m: Any) -> Any:
        return [(ts + step, m)] if ts - t0 >= 140.0 else None

    res = replay(rewrite_tlog(STEP, tmp_path / "step.tlog", shift))
    assert res.report["aircraft"][0]["link"]["reboots"] == 0
    assert res.report["aircraft"][0]["link"]["clock"]["steps"] == 1
    late = _first_raise(res) - _first_raise(clean)
    assert 0.0 <= late <= DETECTION_WINDOW_S
    assert len(_fault(res)) == len(_fault(clean))
    assert not [e for e in res.events if e["fault"] in ("signal_missing", "inputs_stale")]


def test_record_time_leaps_cost_constant_work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A short log whose record times leap forward by an hour ten times over (+23 h in all) makes
    no more silent-link housekeeping than 3x the clean log's (it was up to 3,600 ticks a leap)."""
    src = LOGS / "banshee_nominal.tlog"
    recs = tlog_records(src)[:3000]
    short = tmp_path / "short.tlog"
    rewrite_tlog(src, short, lambda ts, m: None)
    data = Path(short).read_bytes()[: sum(8 + len(f) for _, f in recs)]
    short.write_bytes(data)
    t0 = recs[0][0]
    span = recs[-1][0] - t0
    leaps = [t0 + span * k / 11 for k in range(1, 11)]

    def leap(ts: float, m: Any) -> Any:
        return [(ts + 2.3 * HOUR * sum(ts >= x for x in leaps), m)]

    leapt = rewrite_tlog(short, tmp_path / "leaps.tlog", leap)
    calls = [0]
    real = Aircraft.tick

    def counting(self: Aircraft, recv_t: float, t_rel: float) -> Any:
        calls[0] += 1
        return real(self, recv_t, t_rel)

    monkeypatch.setattr(Aircraft, "tick", counting)
    replay(short)
    clean_calls = calls[0]
    calls[0] = 0
    res = replay(leapt)
    assert calls[0] <= 3 * max(clean_calls, 10)
    assert res.report["aircraft"][0]["link"]["reboots"] == 0
    assert res.report["aircraft"][0]["link"]["clock"]["steps"] == 10
    assert not [e for e in res.events if e["fault"] == "signal_missing"]
