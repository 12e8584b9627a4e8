"""The sharded monitor (``monitor --workers N``): real worker processes, real UDP on loopback.

The same alarms as the in-process monitor and as replay of the recorded flight; an
acknowledgement routed to the worker that owns the aircraft releases its latched alarm; a killed
worker is reported and restarted, its aircraft starting over; a worker that falls behind drops
and counts; rate requests asked by a worker reach the autopilot; signed frames are checked by the
ingest before they go to a worker; no process is left behind after a stop."""

from __future__ import annotations

import asyncio
import hashlib
import os
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import replace
from pathlib import Path

import pytest
from flightgen import Flight, write_flight
from sim_autopilot import SimAutopilot
from test_dashboard import render
from test_monitor import free_udp_port, health_only_config, records, resign, with_monitor

from groundfdi.monitor import shard
from groundfdi.monitor.daemon import Monitor
from groundfdi.monitor.demo import UdpStreamer
from groundfdi.monitor.links import Link
from groundfdi.monitor.rate_requests import MARGIN
from groundfdi.pipelines.airspeed import AirspeedPipeline
from groundfdi.profile import MonitorConfig
from groundfdi.replay import replay
from groundfdi.sinks import read_jsonl

ROOT = Path(__file__).resolve().parent.parent
RATE_HZ = 25.0  # flightgen's message rate: one sample


def key_of(e: dict) -> tuple:
    return e["sysid"], e["pipeline"], e["fault"], e["sensor"]


def _key(e: dict) -> tuple:
    return e["sysid"], e["pipeline"], e["fault"], e["sensor"], e["state"]


async def _until(cond, what: str, timeout: float = 20.0) -> None:  # type: ignore[no-untyped-def]
    """Bounded wait for ``cond()`` (no timing is asserted; the bound only ends a broken run)."""
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        await asyncio.sleep(0.02)


def _live(tmp_path: Path, name: str, recs: list, workers: int, **kw: object) -> tuple[Monitor, list]:
    """The flight streamed over loopback UDP into a monitor; returns it and its events."""
    cfg = health_only_config(tmp_path)
    live: list = []
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], tmp_path / f"{name}.jsonl", sinks=[live.append],
                  record=tmp_path / f"{name}.tlog", workers=workers, fsync=False, **kw)

    async def body() -> None:
        link = mon.links[0]
        await UdpStreamer(recs, ("127.0.0.1", link.local_address[1]), speed=8.0).run()
        await _until(lambda: link.counters.datagrams >= len(recs), "every datagram")
        await _until(lambda: mon.stats.processed >= link.counters.messages, "every message handled")

    asyncio.run(with_monitor(mon, body))
    return mon, [e.to_dict() for e in live]


def test_sharded_in_process_and_replay_give_the_same_alarms(tmp_path: Path) -> None:
    # two aircraft, one per worker (sysid % 2), both pitots frozen at 4 s
    log = write_flight(tmp_path / "two.tlog", Flight(duration=12.0, freeze_airspeed_at=4.0, sysids=(1, 2)))
    recs = records(log)
    one, ev_one = _live(tmp_path, "inproc", recs, workers=0)
    two, ev_two = _live(tmp_path, "sharded", recs, workers=2, dashboard=True)
    assert two.pool is not None and two.pool.dropped == 0 and two.pool.restarts == 0
    assert two.links[0].counters.messages == len(recs) == two.stats.processed
    assert sorted(two.router.aircraft) == [1, 2] and {a.worker for a in two.router.aircraft.values()} == {0, 1}
    ref = [e for e in replay(tmp_path / "sharded.tlog", config=health_only_config(tmp_path)).events]
    assert any(e["state"] == "raised" and e["sysid"] == s for e in ref for s in (1, 2))
    end = 100.0 + 12.0  # the flight's last boot time: after it, the monitors see silent aircraft, replay not
    for got in (ev_one, ev_two):  # per aircraft in order (aircraft of two workers interleave freely)
        for s in (1, 2):
            a = [e for e in got if e["sysid"] == s and e["time_boot_s"] <= end]
            b = [e for e in ref if e["sysid"] == s]
            assert [_key(e) for e in a] == [_key(e) for e in b]
            for x, y in zip(a, b, strict=True):
                assert abs(x["time_boot_s"] - y["time_boot_s"]) <= 1.0 / RATE_HZ + 1e-6
    # the dashboard draws the workers' snapshots as it draws the aircraft themselves
    wide, narrow = render(two, 200, 60), render(two, 80, 24)
    for s in (1, 2):
        assert f"sys{s} testplane - test {s}" in wide and f"FDI AIRSPEED FAULT sys{s} airspeed FROZEN" in narrow
    assert "health    frozen_airspeed_s" in wide and "health: frozen_airspeed_s" in narrow and "2 aircraft" in wide
    # the log holds the same events as the sinks
    assert [_key(e) for e in read_jsonl(tmp_path / "sharded.jsonl")] == [_key(e) for e in ev_two]
    assert all(e["time_boot_s"] <= end for e in ref)


def test_an_acknowledgement_routed_to_the_worker_releases_a_latched_alarm(tmp_path: Path) -> None:
    log = write_flight(tmp_path / "thaw.tlog", Flight(duration=20.0, freeze_airspeed_at=4.0,
                                                     unfreeze_airspeed_at=10.0, gcs_statustext=False))
    recs = records(log)
    cfg = replace(health_only_config(tmp_path), latch_critical=True, operator="test-operator")
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], tmp_path / "a.jsonl", workers=2, fsync=False)
    out: dict = {}

    async def body() -> None:
        link = mon.links[0]
        await UdpStreamer(recs, ("127.0.0.1", link.local_address[1]), speed=8.0).run()
        await _until(lambda: any(e.status == "LATCHED" for e in mon.board.visible()), "the latched alarm")
        vis = mon.board.visible()  # (after the flight, warnings of its silence may be listed too)
        [i] = [k for k, e in enumerate(vis, 1) if e.status == "LATCHED"]
        out["done"] = mon.acknowledge(i)
        key = vis[i - 1].key
        await _until(lambda: key not in mon.board.entries, "the release from the worker")

    asyncio.run(with_monitor(mon, body))
    ev = read_jsonl(tmp_path / "a.jsonl")
    pit = [(e["fault"], e["state"]) for e in ev if e["sensor"] == "airspeed" and e["pipeline"] == "health"
           and e["fault"] in ("airspeed_sensor", "condition_cleared")]
    assert pit == [("airspeed_sensor", "raised"), ("condition_cleared", "raised"),
                   ("airspeed_sensor", "acknowledged"), ("airspeed_sensor", "cleared")], pit
    ack = [e for e in ev if e["state"] == "acknowledged"]
    assert ack[0]["evidence"]["by"] == "test-operator" and [e.key for e in out["done"]] == [key_of(ack[0])]


def test_a_killed_worker_is_reported_restarted_and_its_aircraft_start_over(tmp_path: Path) -> None:
    log = write_flight(tmp_path / "two.tlog", Flight(duration=16.0, sysids=(1, 2), gcs_statustext=False))
    recs = records(log)
    cfg = health_only_config(tmp_path)
    warned: list[str] = []
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], tmp_path / "a.jsonl", workers=2, fsync=False)
    mon._print_warning = warned.append  # type: ignore[method-assign]
    seen: dict = {}

    async def body() -> None:
        assert mon.pool is not None
        link = mon.links[0]
        stream = asyncio.create_task(UdpStreamer(recs, ("127.0.0.1", link.local_address[1]), speed=8.0).run())
        await _until(lambda: {1, 2} <= set(mon.router.aircraft), "both aircraft")
        victim = mon.pool.workers[1]  # owns sys1
        seen["pid"] = victim.proc.pid
        seen["killed_at"] = time.time()
        os.kill(victim.proc.pid, signal.SIGKILL)
        await _until(lambda: mon.pool.restarts == 1, "the restart")
        seen["new_pid"] = mon.pool.workers[1].proc.pid
        seen["stale"] = all(p.stale for p in mon.router.aircraft[1].pipelines)
        await stream
        await _until(lambda: link.counters.datagrams >= len(recs), "every datagram")
        await _until(lambda: mon.router.aircraft[1].link.first_heard > seen["killed_at"], "sys1 heard again")
        seen["sys1_msgs"] = mon.router.aircraft[1].link.messages
        seen["alive"] = mon.pool.workers[1].proc.is_alive()

    asyncio.run(with_monitor(mon, body))
    assert seen["new_pid"] != seen["pid"] and seen["alive"] and seen["stale"]
    assert len(warned) == 1 and "worker 1 (sys 1)" in warned[0] and "restarted" in warned[0], warned
    assert mon.warnings[-1] == warned[0]
    restarted = [e for e in read_jsonl(tmp_path / "a.jsonl") if e["fault"] == shard.RESTARTED]
    assert [(e["sysid"], e["severity"]) for e in restarted] == [(1, "info")]
    # sys1 started over in the new worker: it counts only what it heard after the restart
    assert 0 < seen["sys1_msgs"] < sum(1 for _t, b in recs if b[5] == 1)


def test_a_worker_that_falls_behind_drops_and_counts(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(shard, "WRITE_BUFFER_MAX", 0)  # nothing waits beyond what the pipe holds
    monkeypatch.setattr(shard, "PIPE_BYTES", 4096)
    log = write_flight(tmp_path / "one.tlog", Flight(duration=20.0, gcs_statustext=False))
    recs = records(log)
    mon = Monitor(health_only_config(tmp_path), ["udpin:127.0.0.1:0"], [], None, workers=1, fsync=False)
    seen: dict = {}

    async def body() -> None:
        assert mon.pool is not None
        w = mon.pool.workers[0]
        os.kill(w.proc.pid, signal.SIGSTOP)  # a worker that takes nothing
        try:
            for t, b in recs:  # one message per frame, by hand
                mon.links[0].feed_datagram(b, ("127.0.0.1", 9), t)
                mon.pool.flush()
            seen["dropped"] = mon.pool.dropped
            seen["buffered"] = w.out.get_write_buffer_size()
        finally:
            os.kill(w.proc.pid, signal.SIGCONT)
        await _until(lambda: mon.stats.processed + mon.pool.dropped == len(recs), "what was not dropped")

    asyncio.run(with_monitor(mon, body))
    # the pipe filled, the rest was dropped and counted; what got through was handled, nothing else lost
    assert 0 < seen["dropped"] < len(recs) and seen["buffered"] > 0
    assert mon.links[0].counters.messages == len(recs) and mon.stats.processed == len(recs) - seen["dropped"]


def _marked(token: str) -> list[int]:
    """Processes whose environment carries ``token`` (every child of the monitor inherits it)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                env = (d / "environ").read_bytes()
                stat = (d / "stat").read_text().split()
            except OSError:
                continue
            if token.encode() in env and stat[2] != "Z":
                out.append(int(d.name))
    return out


@pytest.mark.parametrize("how", ["ctrl-c", "kill -9"])
def test_no_worker_outlives_the_monitor(tmp_path: Path, how: str) -> None:
    """Ctrl-C stops the workers; an ingest killed outright (SIGKILL: nothing of it runs) leaves
    its workers reading a pipe with no writer: they end too, as does multiprocessing's server."""
    token = f"GROUNDFDI_SHARD_TEST={uuid.uuid4().hex}"
    env = {**os.environ, "PYTHONPATH": str(ROOT), token.split("=")[0]: token.split("=")[1]}
    cfg = tmp_path / "monitor.toml"
    cfg.write_text('[aircraft.1]\nprofile = "banshee"\n')
    proc = subprocess.Popen([sys.executable, "-m", "groundfdi.cli", "monitor", "--no-dashboard", "--workers", "2",
                             "--config", str(cfg), "--connect", f"udpin:127.0.0.1:{free_udp_port()}",
                             "--alarm-log", str(tmp_path / "a.jsonl"), "--duration", "60"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()  # printed once the workers are started
        assert first.startswith("groundfdi monitor:"), first + proc.stdout.read()
        children = set(_marked(token)) - {proc.pid}
        assert len(children) >= 3  # two workers and multiprocessing's forkserver (and resource tracker)
        proc.send_signal(signal.SIGINT if how == "ctrl-c" else signal.SIGKILL)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    end = time.monotonic() + 30  # (a margin for a busy machine: the loop ends as soon as they are gone)
    while _marked(token) and time.monotonic() < end:
        time.sleep(0.05)
    assert _marked(token) == []
    if how == "ctrl-c":
        assert proc.returncode == 130, out
        assert "stopped:" in out and "Traceback" not in out
    else:
        assert proc.returncode == -signal.SIGKILL


def test_rate_requests_from_a_worker_reach_the_autopilot() -> None:
    port = free_udp_port()
    mon = Monitor(MonitorConfig(), [f"udpin:127.0.0.1:{port}"], [], "", request_rates=True, workers=1, fsync=False)
    ap = SimAutopilot(port, "interval", 6.0)

    async def body() -> None:
        ap.start()
        while ap.is_alive():
            await asyncio.sleep(0.05)

    try:
        asyncio.run(with_monitor(mon, body))
    finally:
        ap.stop()
        ap.join(5)
    # asked by the worker's requester, sent by the ingest, answered (the second asked after the first's ack)
    ask = AirspeedPipeline.min_rates_hz["groundspeed"] * MARGIN
    assert [w for _, w in ap.requests] == [f"interval GPS_RAW_INT {ask:.3g}", "interval VFR_HUD 10"]
    assert mon.rates is None and mon.links[0].counters.sent > 0
    # ... and the dashboard shows the worker's request as it shows an in-process one
    assert "rates asked (interval)" in render(mon, 200, 60)


def test_signed_frames_are_checked_by_the_ingest_before_they_go_to_a_worker(tmp_path: Path) -> None:
    """Sharded, the link hands on raw frames (``on_frame``) after the same checks: the signature
    first, then the stream's timestamp; the bytes handed on are the frame as received."""
    key = hashlib.sha256(b"k").digest()
    got: list[tuple[int, bytes]] = []
    link = Link("udpin:127.0.0.1:0", lambda *_: None, signing_key=key, require_signing=True,
                on_frame=lambda _l, _a, frame, sysid, _t: got.append((sysid, frame)))
    log = write_flight(tmp_path / "one.tlog", Flight(duration=4.0, gcs_statustext=False))
    recs = records(log)[:100]
    good = resign(recs, 1, key)
    for group in (good, resign(recs, 2, None), resign(recs, 3, hashlib.sha256(b"x").digest())):
        for _t, b in group:
            link.feed_datagram(b, ("127.0.0.1", 5), 0.0)
    link.feed_datagram(resign(recs[:1], 1, key, timestamp=5)[0][1], ("127.0.0.1", 5), 0.0)  # a replay
    assert got == [(1, b) for _t, b in good]
    c = link.counters
    assert (c.messages, c.unsigned_dropped, c.bad_signature_dropped, c.replayed_dropped) == (100, 100, 100, 1)
