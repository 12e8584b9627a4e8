"""The monitor's recording (``--record``): a .tlog of every packet it accepted, at its reception
time, on disk once its batch is handled; replayed, it gives the live run's alarms at the same
times (within one sample)."""

from __future__ import annotations

import asyncio
import datetime
import socket
from pathlib import Path

from flightgen import Flight, write_flight
from test_monitor import health_only_config, records, with_monitor

from groundfdi.cli import main as cli_main
from groundfdi.monitor.daemon import Monitor
from groundfdi.monitor.demo import UdpStreamer
from groundfdi.monitor.record import default_record_path
from groundfdi.replay import replay
from groundfdi.telemetry.tlog import tlog_records

RATE_HZ = 25.0  # flightgen's message rate: one sample


def _key(e: dict) -> tuple:
    return e["sysid"], e["pipeline"], e["fault"], e["sensor"], e["state"]


def test_a_live_run_recorded_and_replayed_gives_the_same_alarms_at_the_same_times(tmp_path: Path) -> None:
    log = write_flight(tmp_path / "frozen.tlog", Flight(duration=14.0, freeze_airspeed_at=4.0))
    recs = records(log)
    cfg = health_only_config(tmp_path)
    rec = tmp_path / "heard.tlog"
    live: list = []
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], tmp_path / "a.jsonl", sinks=[live.append], record=rec)
    on_disk: list[int] = []

    async def body() -> None:
        link = mon.links[0]
        await UdpStreamer(recs, ("127.0.0.1", link.local_address[1]), speed=4.0).run()
        for _ in range(200):  # bounded: until every datagram sent is counted
            if link.counters.datagrams >= len(recs):
                break
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.05)
        on_disk.append(len(tlog_records(rec)))  # before the monitor stops: flushed per batch already

    asyncio.run(with_monitor(mon, body))
    c = mon.links[0].counters
    assert c.datagrams == len(recs) and c.messages == len(recs)  # loopback at 4x: nothing lost
    got = tlog_records(rec)
    assert on_disk == [len(recs)]
    # every accepted packet, byte for byte, in the order heard, stamped with its reception time
    assert [b for _t, b in got] == [b for _t, b in recs]
    times = [t for t, _b in got]
    assert times == sorted(times) and times[-1] - times[0] < recs[-1][0] - recs[0][0]  # heard at 4x
    ref = replay(rec, config=cfg).events
    now = [e.to_dict() for e in live]
    assert [_key(e) for e in now] == [_key(e) for e in ref] and any(e["state"] == "raised" for e in ref)
    for a, b in zip(now, ref, strict=True):
        assert abs(a["time_boot_s"] - b["time_boot_s"]) <= 1.0 / RATE_HZ + 1e-6


def test_the_recording_is_on_by_default_next_to_the_alarm_log(tmp_path: Path) -> None:
    assert default_record_path(tmp_path / "flight.jsonl", datetime.datetime(2026, 12, 17, 21, 5, 0)) == (
        tmp_path / "flight-20261217-210500.tlog")
    cfg = tmp_path / "monitor.toml"
    cfg.write_text('[aircraft.1]\nprofile = "banshee"\n')
    port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port.bind(("127.0.0.1", 0))
    url = f"udpin:127.0.0.1:{port.getsockname()[1]}"
    port.close()
    base = ["monitor", "--no-dashboard", "--config", str(cfg), "--connect", url, "--duration", "0.2"]
    assert cli_main([*base, "--alarm-log", str(tmp_path / "on.jsonl")]) == 0
    assert [p.name[:3] for p in tmp_path.glob("on-*.tlog")] == ["on-"]
    assert cli_main([*base, "--alarm-log", str(tmp_path / "off.jsonl"), "--no-record"]) == 0
    assert not list(tmp_path.glob("off*.tlog"))
    assert cli_main([*base, "--alarm-log", str(tmp_path / "x.jsonl"), "--record", str(tmp_path / "r.tlog")]) == 0
    assert (tmp_path / "r.tlog").exists() and not list(tmp_path.glob("x-*.tlog"))
