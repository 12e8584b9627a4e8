"""The dashboard rendered by rich Console(record=True) at 80x24 and 200x60, and the
operator's acknowledgement (bell, banner, JSONL record, cleared-unacknowledged listing)."""

from __future__ import annotations

import asyncio
import re
from dataclasses import replace
from io import StringIO
from pathlib import Path

import pytest
from flightgen import Flight, write_flight
from rich.console import Console

from groundfdi.events import Event
from groundfdi.monitor.board import AlarmBoard
from groundfdi.monitor.daemon import Monitor
from groundfdi.monitor.dashboard import Dashboard, handle_key, run_dashboard
from groundfdi.monitor.terminal import load_config
from groundfdi.sinks import read_jsonl
from groundfdi.telemetry.tlog import read_tlog

ROOT = Path(__file__).resolve().parent.parent


class FakeClock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def fed_monitor(tmp_path: Path) -> tuple[Monitor, FakeClock]:
    """Three aircraft; sys1's pitot freezes at 6 s; sys3 falls silent at 12 s (the flight
    lasts 20 s). Messages go through ``dispatch`` with their record times as receive times."""
    log = write_flight(tmp_path / "three.tlog", Flight(duration=20.0, freeze_airspeed_at=6.0, sysids=(1, 2, 3),
                                                      gcs_statustext=False))
    recs = list(read_tlog(log))
    clock = FakeClock(recs[0][0])
    mon = Monitor(load_config(str(ROOT / "configs" / "monitor.toml")), [], [], tmp_path / "a.jsonl",
                  clock=clock, fsync=False)
    mon.t0 = recs[0][0]
    next_hk = mon.t0
    for t, m in recs:
        clock.t = t
        if m.get_srcSystem() == 3 and t - mon.t0 > 12.0:
            continue
        mon.dispatch(None, None, m, t)
        if t >= next_hk:
            mon.housekeeping(t)
            next_hk = t + 0.25
    clock.t += 0.2
    mon.housekeeping(clock.t)
    return mon, clock


@pytest.fixture
def mon(tmp_path: Path) -> tuple[Monitor, FakeClock]:
    return fed_monitor(tmp_path)


def render(mon: Monitor, width: int, height: int) -> str:
    con = Console(file=StringIO(), force_terminal=True, record=True, width=width, height=height)
    con.print(Dashboard(mon))
    return con.export_text()


@pytest.mark.parametrize("size", [(80, 24), (200, 60)])
def test_dashboard_shows_aircraft_link_state_and_alarm(mon: tuple[Monitor, FakeClock], size: tuple[int, int]) -> None:
    m, _ = mon
    assert 3 in m.lost and 1 not in m.lost  # sys3 silent for 8 s
    text = render(m, *size)
    lines = text.splitlines()
    assert len(lines) <= size[1] and max(len(x) for x in lines) <= size[0]
    for s in ("sys1 banshee", "sys2 citation", "sys3 vireo"):
        assert s in text
    assert "LINK LOST" in text
    assert "ALARM  FDI AIRSPEED FAULT sys1 airspeed FROZEN" in text  # the banner
    assert "FDI AIRSPEED FAULT sys1 airspeed FROZEN" in "\n".join(lines[3:])  # and the list
    if size[0] >= 120:
        # the detailed layout: the test statistics against thresholds and estimator state
        assert re.search(r"R1 [-\d.e]+/[\d.]+ +R2 [-\d.e]+/[\d.]+", text)
        assert "adapting" in text or "FROZEN" in text
        assert "Banshee (engine, pitot)" in text and "HIGHRES_IMU" in text
        assert "recent events" in text


def test_dashboard_fits_many_alarms_at_80x24(mon: tuple[Monitor, FakeClock]) -> None:
    m, clock = mon
    for k in range(30):  # more alarms than rows: the list is cut, and says so
        m.emit([Event(20.0, 120.0, 1, "airspeed", f"fault_{k}", "airspeed", "raised", "warning", "x")])
    text = render(m, 80, 24)
    assert len(text.splitlines()) <= 24 and "more" in text


def test_acknowledge_silences_and_is_logged(mon: tuple[Monitor, FakeClock], tmp_path: Path) -> None:
    m, clock = mon
    assert m.board.ringing
    clock.t += 1.0
    stop = asyncio.Event()
    handle_key(m, "a", stop)
    assert not m.board.ringing and not stop.is_set()
    acks = [r for r in read_jsonl(tmp_path / "a.jsonl") if r["state"] == "acknowledged"]
    assert acks and all(r["unix"] == pytest.approx(clock.t, abs=1e-3) for r in acks)
    assert any(r["fault"] == "airspeed_sensor" and r["sysid"] == 1 for r in acks)
    # the alarm manager's state knows it was acknowledged too
    st = m.router.aircraft[1].alarms["health"].states["airspeed_sensor/airspeed"]
    assert st.raised and st.acknowledged
    text = render(m, 80, 24)
    assert "ALARM  FDI" not in text and "acknowledged" in text  # banner no longer shouts
    assert "FDI AIRSPEED FAULT sys1 airspeed FROZEN" in text  # still listed while active
    handle_key(m, "q", stop)
    assert stop.is_set()


def test_cleared_unacknowledged_stays_listed() -> None:
    b = AlarmBoard()
    raised = Event(10.0, 110.0, 1, "airspeed", "airspeed_sensor", "airspeed", "raised", "critical", "bias",
                   {"magnitude": 6.8}, short="+6.8m/s R1+R2")
    cleared = Event(20.0, 120.0, 1, "airspeed", "airspeed_sensor", "airspeed", "cleared", "critical", "ok")
    b.apply(raised, 1000.0)
    assert b.ringing and b.visible()[0].text == "FDI AIRSPEED FAULT sys1 +6.8m/s R1+R2"
    b.apply(cleared, 1010.0)
    assert not b.ringing  # nothing active: no bell
    [e] = b.visible()
    assert e.status == "CLEARED unack" and e.estimate == {"magnitude": 6.8}
    b.apply(raised, 1020.0)  # back before anybody looked: active and unacknowledged again
    assert b.visible()[0].status == "ACTIVE" and b.visible()[0].times_raised == 2
    b.apply(cleared, 1030.0)
    assert [x.key for x in b.acknowledge(1, 1040.0)] == [e.key]
    assert b.visible() == [] and b.history[0].ack_unix == 1040.0
    # info events are in the recent list, never on the board
    b.apply(Event(1.0, 1.0, 1, "health", "signal_missing", "roll", "raised", "info", "no roll"), 1050.0)
    assert b.visible() == [] and b.recent[-1][1].fault == "signal_missing"


def test_live_dashboard_loop_refreshes_and_rings(mon: tuple[Monitor, FakeClock]) -> None:
    m, _ = mon
    buf = StringIO()
    con = Console(file=buf, force_terminal=True, width=100, height=30)

    async def main() -> None:
        await run_dashboard(m, asyncio.Event(), duration=0.6, console=con)

    asyncio.run(main())
    out = buf.getvalue()
    assert "\x07" in out  # the bell, for the unacknowledged alarm
    assert "FDI AIRSPEED FAULT sys1" in out


def test_dashboard_in_a_terminal_quits_on_q(tmp_path: Path) -> None:
    """`groundfdi monitor` with its dashboard on a real (pseudo) terminal: it draws, reads
    single keys, and `q` leaves cleanly with the terminal restored."""
    import os
    import pty
    import select
    import subprocess
    import sys
    import time

    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "groundfdi.cli", "monitor", "--connect", "udpin:127.0.0.1:0",
                             "--config", str(ROOT / "configs" / "monitor.toml"),
                             "--alarm-log", str(tmp_path / "a.jsonl"), "--duration", "60"],
                            stdin=slave, stdout=slave, stderr=slave, close_fds=True,
                            env={**os.environ, "COLUMNS": "100", "LINES": "30", "TERM": "xterm-256color"})
    os.close(slave)
    out = b""
    try:
        deadline = time.time() + 40
        while b"waiting for telemetry" not in out and time.time() < deadline:
            if select.select([master], [], [], 0.2)[0]:
                try:
                    out += os.read(master, 65536)
                except OSError:
                    break
        assert b"waiting for telemetry" in out and b"groundfdi" in out
        os.write(master, b"q")
        rc = proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert rc == 0


@pytest.mark.parametrize("size", [(80, 24), (200, 60)])
def test_twenty_aircraft_still_fit(tmp_path: Path, size: tuple[int, int]) -> None:
    """More aircraft than rows: one line each, the alarmed one first, the rest counted."""
    log = write_flight(tmp_path / "many.tlog", Flight(duration=10.0, freeze_airspeed_at=2.0,
                                                     sysids=tuple(range(1, 21)), gcs_statustext=False))
    recs = list(read_tlog(log))
    clock = FakeClock(recs[0][0])
    cfg = replace(load_config(str(ROOT / "configs" / "monitor.toml")), adopt_unknown=True)  # sys4-20 too
    mon = Monitor(cfg, [], [], "", clock=clock)
    mon.t0 = recs[0][0]
    for t, m in recs:
        clock.t = t
        if m.get_srcSystem() == 7 or t - mon.t0 < 5.0:  # only sys7's pitot is seen freezing
            mon.dispatch(None, None, m, t)
    text = render(mon, *size)
    lines = text.splitlines()
    assert len(lines) <= size[1] and max(len(x) for x in lines) <= size[0]
    assert "sys7 " in text and "FDI AIRSPEED FAULT sys7 airspeed FROZEN" in text
    assert "more" in text or all(f"sys{s} " in text for s in range(1, 21))


def _fed(tmp_path: Path, latch: bool) -> tuple[Monitor, FakeClock]:
    """sys1's pitot frozen from 4 s to 12 s of a 24 s flight, through the monitor by hand."""
    log = write_flight(tmp_path / "thaw.tlog", Flight(duration=24.0, freeze_airspeed_at=4.0,
                                                     unfreeze_airspeed_at=12.0, gcs_statustext=False))
    recs = list(read_tlog(log))
    clock = FakeClock(recs[0][0])
    cfg = replace(load_config(str(ROOT / "configs" / "monitor.toml")), latch_critical=latch,
                              operator="test-operator")
    m = Monitor(cfg, [], [], tmp_path / "a.jsonl", clock=clock, fsync=False)
    m.t0 = recs[0][0]
    for t, msg in recs:
        clock.t = t
        m.dispatch(None, None, msg, t)
    return m, clock


def test_a_critical_alarm_latches_until_cleared_and_acknowledged(tmp_path: Path) -> None:
    m, clock = _fed(tmp_path, latch=True)
    ev = read_jsonl(tmp_path / "a.jsonl")
    pit = [(e["fault"], e["state"]) for e in ev if e["pipeline"] == "health" and e["sensor"] == "airspeed"]
    # the condition cleared after the thaw, the alarm did not: it waits for the operator
    assert pit == [("airspeed_sensor", "raised"), ("condition_cleared", "raised")], pit
    [entry] = m.board.visible()
    assert entry.status == "LATCHED" and m.board.ringing
    text = render(m, 200, 60)
    assert "LATCHED" in text and "health/airspeed_sensor latched: condition cleared" in text  # list, events
    clock.t += 2.0
    done = m.acknowledge()
    assert [e.key for e in done] == [entry.key]
    ev = read_jsonl(tmp_path / "a.jsonl")
    ack = [e for e in ev if e["state"] == "acknowledged"]
    assert len(ack) == 1 and ack[0]["evidence"]["by"] == "test-operator" and "test-operator" in ack[0]["message"]
    assert ack[0]["unix"] == pytest.approx(clock.t, abs=1e-3)
    cleared = [e for e in ev if e["fault"] == "airspeed_sensor" and e["state"] == "cleared"]
    assert len(cleared) == 1 and ev.index(cleared[0]) > ev.index(ack[0])  # cleared by the acknowledgement
    assert m.board.visible() == [] and not m.board.ringing
    st = m.router.aircraft[1].alarms["health"].states["airspeed_sensor/airspeed"]
    assert not st.raised


def test_without_latching_the_alarm_clears_with_its_condition(tmp_path: Path) -> None:
    m, _ = _fed(tmp_path, latch=False)
    pit = [(e["fault"], e["state"]) for e in read_jsonl(tmp_path / "a.jsonl")
           if e["pipeline"] == "health" and e["sensor"] == "airspeed"]
    assert pit == [("airspeed_sensor", "raised"), ("airspeed_sensor", "cleared")], pit
