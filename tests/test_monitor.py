"""The live monitor end to end on loopback: simulator -> UDP -> monitor -> STATUSTEXT + JSONL.

Every test binds to 127.0.0.1 only, on free ports, with bounded loops and timeouts.
"""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from flightgen import Flight, write_flight
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from groundfdi.monitor.demo import UdpStreamer
from groundfdi.monitor.links import parse_url
from groundfdi.profile import MonitorConfig
from groundfdi.replay import replay
from groundfdi.sinks import read_jsonl
from groundfdi.telemetry.tlog import read_tlog

ROOT = Path(__file__).resolve().parent.parent


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def records(path: Path, sysids: tuple[int, ...] | None = None) -> list[tuple[float, bytes]]:
    """A tlog's frames with their record times (optionally only some system ids)."""
    return [(t, bytes(m.get_msgbuf())) for t, m in read_tlog(path)
            if sysids is None or m.get_srcSystem() in sysids]


def faults(events: list[dict], sysid: int | None = None) -> set[tuple[int, str, str, str]]:
    """(sysid, pipeline, fault, state) of the critical/warning events of pipelines."""
    return {(e["sysid"], e["pipeline"], e["fault"], e["state"]) for e in events
            if e["severity"] in ("critical", "warning") and e["pipeline"] != "link"
            and e["state"] in ("raised", "cleared") and (sysid is None or e["sysid"] == sysid)}


def collect_statustext(conn: mavutil.mavfile, until: float) -> list[tuple[int, int, str]]:
    out = []
    while time.time() < until:
        m = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
        if m is not None:
            out.append((m.get_srcSystem(), m.severity, m.text))
    return out


@pytest.fixture(scope="module")
def frozen(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short flight of sys1 whose pitot freezes at 4 s (the health pipeline's
    critical airspeed_sensor alarm 4 s later)."""
    return write_flight(tmp_path_factory.mktemp("mon") / "frozen.tlog",
                        Flight(duration=14.0, freeze_airspeed_at=4.0, gcs_statustext=False))


def test_cli_end_to_end_statustext_and_jsonl(frozen: Path, tmp_path: Path) -> None:
    """simulator -> UDP -> `groundfdi monitor --no-dashboard` -> STATUSTEXT to a pymavlink
    listener (text, severity, our system id) and the same events in the JSONL log."""
    mon_port, gcs_port = free_udp_port(), free_udp_port()
    log = tmp_path / "alarms.jsonl"
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", dialect="ardupilotmega")
    proc = subprocess.Popen(
        [sys.executable, "-m", "groundfdi.cli", "monitor", "--no-dashboard",
         "--config", str(ROOT / "configs" / "monitor.toml"),
         "--connect", f"udpin:127.0.0.1:{mon_port}", "--statustext-out", f"udpout:127.0.0.1:{gcs_port}",
         "--alarm-log", str(log), "--duration", "30"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        # wait for the monitor to listen (it announces itself with a HEARTBEAT on the outputs)
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
        assert hb is not None and hb.get_srcSystem() == 254 and hb.get_srcComponent() == 191
        assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
        recs = records(frozen)
        sim = UdpStreamer(recs, ("127.0.0.1", mon_port), speed=3.0)
        asyncio.run(sim.run())
        got = collect_statustext(gcs, time.time() + 1.5)
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=20)
        gcs.close()
    assert proc.returncode == 0, out
    frozen_txt = [g for g in got if g[2].startswith("FDI AIRSPEED FAULT sys1 airspeed FROZEN")]
    assert frozen_txt, got
    src, sev, text = frozen_txt[0]
    assert src == 254 and sev == mavlink2.MAV_SEVERITY_CRITICAL and len(text) <= 50
    ev = read_jsonl(log)
    crit = [e for e in ev if e["severity"] == "critical" and e["state"] == "raised"]
    assert any(e["pipeline"] == "health" and e["fault"] == "airspeed_sensor" and e["sysid"] == 1
               and e["estimate"]["kind"] == "frozen" for e in crit)
    # every STATUSTEXT sent is an event in the log, in the same order
    from groundfdi.events import Event
    from groundfdi.sinks import statustext

    logged = [statustext(Event(**{k: e[k] for k in ("t", "time_boot_s", "sysid", "pipeline", "fault",
                                                     "sensor", "state", "severity", "message")}))
              for e in ev if e["severity"] in ("critical", "warning")]
    sent = [g[2] for g in got]
    assert all(any(lg.startswith(s[:20]) for lg in logged) for s in sent)
    # the health pipeline's alarms are the ones replay finds in the same flight (the other
    # pipelines see the live receive clock on messages without a boot clock, so their timing
    # may differ from the log's record times)
    health = [e for e in ev if e["pipeline"] == "health"]
    replayed = [e for e in replay(frozen, config=ROOT / "configs" / "monitor.toml").events if e["pipeline"] == "health"]
    assert faults(health) == faults(replayed) and faults(health)
    assert "sys1: new aircraft, profile banshee" in out


def test_url_forms() -> None:
    assert parse_url("udpin:127.0.0.1:14550") == ("udpin", "127.0.0.1", 14550, 0)
    assert parse_url("udp:0.0.0.0:14550")[0] == "udpin"
    assert parse_url("udpout:10.0.0.2:14551") == ("udpout", "10.0.0.2", 14551, 0)
    assert parse_url("tcp:localhost:5760") == ("tcp", "localhost", 5760, 0)
    assert parse_url("/dev/ttyUSB0,57600") == ("serial", "/dev/ttyUSB0", 0, 57600)
    with pytest.raises(ValueError):
        parse_url("udpin:14550")


def test_listening_beyond_loopback_needs_allow_remote() -> None:
    from groundfdi.monitor.daemon import Monitor

    with pytest.raises(ValueError, match="allow-remote"):
        Monitor(MonitorConfig(), ["udpin:0.0.0.0:0"], [], None)
    mon = Monitor(MonitorConfig(), ["udpin:0.0.0.0:0"], [], None, allow_remote=True)
    assert mon.links[0].host == "0.0.0.0"



# ---------------------------------------------------------------------- harness
HEALTH_ONLY = """
[airframe]
name = "testplane"
description = "flightgen test airframe: health checks only (flightgen is not a physics model)"
stall_speed = 25.0
cruise_speed = 40.0
max_speed = 80.0

[telemetry]
airspeed_kind = "IAS"

[pipelines]
run = ["health"]
"""


def health_only_config(tmp_path: Path, **kw: object) -> MonitorConfig:
    """Monitor config for the framework tests: sys1-3 fly a health-only profile, so the
    link, routing and signing behaviour is tested apart from the diagnosis methods."""
    from groundfdi.profile import AircraftEntry

    p = tmp_path / "testplane.toml"
    p.write_text(HEALTH_ONLY)
    return MonitorConfig(default_profile=str(p), link_lost_s=3.0,
                         aircraft={str(s): AircraftEntry(str(p), f"test {s}") for s in (1, 2, 3)}, **kw)


async def with_monitor(mon, body):  # type: ignore[no-untyped-def]
    await mon.start()
    try:
        return await asyncio.wait_for(body(), timeout=60)
    finally:
        await mon.stop()


def statustexts(datagrams: list[bytes], key: bytes | None = None) -> list[tuple[int, int, str, bool]]:
    """(source system, severity, text, signed) of the STATUSTEXT frames in datagrams."""
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
    out = []
    for d in datagrams:
        for m in mav.parse_buffer(d) or []:
            if m.get_type() == "STATUSTEXT":
                out.append((m.get_srcSystem(), m.severity, m.text, m.get_signed()))
    return out


def frozen_raised(events: list[dict], sysid: int) -> list[dict]:
    return [e for e in events if e["sysid"] == sysid and e["fault"] == "airspeed_sensor"
            and e["state"] == "raised" and e["severity"] == "critical"]


# ---------------------------------------------------------------------- several aircraft, two links
def test_several_aircraft_on_one_link_and_on_two_links(tmp_path: Path) -> None:
    from groundfdi.monitor.daemon import Monitor

    a = write_flight(tmp_path / "a.tlog", Flight(duration=10.0, freeze_airspeed_at=2.0, sysids=(1, 2),
                                                 gcs_statustext=False))
    b = write_flight(tmp_path / "b.tlog", Flight(duration=10.0, freeze_airspeed_at=2.0, sysids=(3,), seed=2,
                                                 gcs_statustext=False))
    log = tmp_path / "alarms.jsonl"
    mon = Monitor(health_only_config(tmp_path), ["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"], [], log)
    streams: dict[str, UdpStreamer] = {}

    async def body() -> None:
        pa, pb = (lk.local_address[1] for lk in mon.links)
        streams["a"] = UdpStreamer(records(a), ("127.0.0.1", pa), speed=4.0)  # one radio, two aircraft
        streams["b"] = UdpStreamer(records(b), ("127.0.0.1", pb), speed=4.0)  # a second link
        await asyncio.gather(streams["a"].run(), streams["b"].run())
        await asyncio.sleep(0.3)

    asyncio.run(with_monitor(mon, body))
    assert sorted(mon.router.aircraft) == [1, 2, 3]
    la, lb = mon.links
    assert set(la.counters.by_sysid) == {1, 2} and set(lb.counters.by_sysid) == {3}
    assert mon.aircraft_links == {1: [la], 2: [la], 3: [lb]}
    assert la.counters.messages + lb.counters.messages == streams["a"].sent + streams["b"].sent
    ev = read_jsonl(log)
    for s in (1, 2, 3):
        assert len(frozen_raised(ev, s)) == 1
    # each alarm went back on its aircraft's own link only, from our system id
    back_a = statustexts(streams["a"].received)
    back_b = statustexts(streams["b"].received)
    assert {t[2].split()[3] for t in back_a} == {"sys1", "sys2"} and all(t[0] == 254 for t in back_a)
    assert {t[2].split()[3] for t in back_b} == {"sys3"}
    # and the 1 Hz HEARTBEAT reached both links' peers
    for s in streams.values():
        mav = mavlink2.MAVLink(None)
        hbs = [m for d in s.received for m in (mav.parse_buffer(d) or []) if m.get_type() == "HEARTBEAT"]
        assert hbs and all(m.get_srcSystem() == 254 for m in hbs)


# ---------------------------------------------------------------------- link loss and reboot
class FakeClock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def drive(mon, clock: FakeClock, msgs: list, extra_s: float = 0.0, step: float = 0.25,  # type: ignore[no-untyped-def]
          at: dict | None = None) -> None:
    """Feed messages at their record times as receive times, with the monitor's 4 Hz
    housekeeping running through silences too; ``at[t] = fn`` runs fn at time t."""
    t0 = msgs[0][0]
    mon.t0 = t0
    i, n = 0, len(msgs)
    t = t0
    at = dict(at or {})
    while i < n or t <= msgs[-1][0] + extra_s:
        while i < n and msgs[i][0] <= t:
            clock.t = msgs[i][0]
            mon.dispatch(None, None, msgs[i][1], msgs[i][0])
            i += 1
        clock.t = t
        mon.housekeeping(t)
        for k in [k for k in at if k <= t - t0]:
            at.pop(k)()
        t += step


def test_link_loss_shows_link_lost_raises_no_fault_and_resumes(tmp_path: Path) -> None:
    from groundfdi.monitor.daemon import Monitor

    log = write_flight(tmp_path / "gap.tlog", Flight(duration=30.0, gap=(8.0, 18.0), gcs_statustext=False))
    clock = FakeClock()
    mon = Monitor(health_only_config(tmp_path), [], [], tmp_path / "a.jsonl", clock=clock, fsync=False)
    seen: dict[str, object] = {}

    def during_gap() -> None:
        seen["lost"] = set(mon.lost)
        seen["text"] = _render(mon)

    drive(mon, clock, list(read_tlog(log)), at={14.0: during_gap, 25.0: lambda: seen.update(after=set(mon.lost))})
    assert seen["lost"] == {1} and "LINK LOST" in seen["text"]  # type: ignore[operator]
    assert seen["after"] == set()
    ev = read_jsonl(tmp_path / "a.jsonl")
    assert not [e for e in ev if e["severity"] == "critical"]  # missing data is never a fault alarm
    lost = [e for e in ev if e["fault"] == "link_lost"]
    assert [e["state"] for e in lost] == ["raised", "cleared"]
    assert 8.0 + 3.0 <= lost[0]["t"] <= 8.0 + 3.6 and 18.0 <= lost[1]["t"] <= 18.6
    ac = mon.router.aircraft[1]
    assert ac.link.reboots == 0 and ac.link.last_heard == pytest.approx(mon.t0 + 30.0, abs=0.1)
    # the pipeline resumed: its missing-signal notes raised in the gap cleared after it
    miss = [e for e in ev if e["fault"] == "signal_missing" and e["sensor"] == "roll"]
    assert [e["state"] for e in miss] == ["raised", "cleared"] and miss[1]["t"] > 18.0


def test_reboot_resets_time_base_without_false_alarm(tmp_path: Path) -> None:
    from groundfdi.monitor.daemon import Monitor

    log = write_flight(tmp_path / "reboot.tlog", Flight(duration=30.0, reboot_at=12.0, freeze_airspeed_at=20.0,
                                                       gcs_statustext=False))
    clock = FakeClock()
    mon = Monitor(health_only_config(tmp_path), [], [], tmp_path / "a.jsonl", clock=clock, fsync=False)
    drive(mon, clock, list(read_tlog(log)))
    ev = read_jsonl(tmp_path / "a.jsonl")
    reboots = [e for e in ev if e["fault"] == "vehicle_reboot"]
    assert len(reboots) == 1 and reboots[0]["severity"] == "info" and 11.9 <= reboots[0]["t"] <= 12.2
    assert mon.router.aircraft[1].link.reboots == 1
    crit = [e for e in ev if e["severity"] == "critical"]
    # the only fault alarm is the real one after the reboot, on the new boot clock (~1 s at 12 s)
    assert len(crit) == 1 and crit[0]["fault"] == "airspeed_sensor"
    assert 24.0 <= crit[0]["t"] <= 26.0 and crit[0]["time_boot_s"] == pytest.approx(crit[0]["t"] - 11.0, abs=0.2)
    assert not [e for e in ev if e["fault"] == "link_lost"]


def _render(mon) -> str:  # type: ignore[no-untyped-def]
    from io import StringIO

    from rich.console import Console

    from groundfdi.monitor.dashboard import Dashboard

    con = Console(file=StringIO(), force_terminal=True, record=True, width=80, height=24)
    con.print(Dashboard(mon))
    return con.export_text()
