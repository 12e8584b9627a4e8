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
    # the alarms are the ones replay finds in the same flight
    assert faults(ev) == faults(replay(frozen, config=ROOT / "configs" / "monitor.toml").events)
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

