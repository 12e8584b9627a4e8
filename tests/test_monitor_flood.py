"""A flood of random junk and malformed MAVLink on the monitor's UDP port, interleaved with
a real aircraft: no crash, the aircraft's alarms unchanged, each datagram counted once in its class.

What is asserted never depends on the machine's load: the datagrams are fed to the link by hand,
or sent over the loopback in lock-step with the monitor (each chunk counted before the next is
sent, so the kernel never drops one), both with every class count exact and the alarms those of
the clean replay; and a blast from another process, where the kernel drops what the monitor
cannot take, asserts only what the code guarantees (every datagram received classified once, no
aircraft made of junk), and prints, never asserts, how much got through."""

from __future__ import annotations

import asyncio
import random
import socket
import struct
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from flightgen import Flight, write_flight
from floodgen import FLOODER, junk_pool, labelled_flood, stranger_heartbeat
from test_monitor import faults, health_only_config, records, with_monitor

from groundfdi.monitor.daemon import Monitor
from groundfdi.monitor.demo import UdpStreamer
from groundfdi.monitor.ingest import DROP_CLASSES, LinkCounters
from groundfdi.replay import replay
from groundfdi.sinks import read_jsonl

N_JUNK = 100_000
N_JUNK_FED = 40_000  # interleaved with the real flight's frames
CHUNK = 500  # at most this many datagrams sent before waiting for the monitor to count them (lock-step)
FLOOD_S = 0.0  # 0: one blast as fast as the loopback takes it; > 0: spread over this many seconds


def _frozen_flight_and_junk(tmp_path: Path) -> tuple[Path, list, list[bytes], Any]:
    """A short flight whose pitot freezes at 4 s, its records, a junk pool made from them, a config."""
    log = write_flight(tmp_path / "frozen.tlog", Flight(duration=14.0, freeze_airspeed_at=4.0,
                                                       gcs_statustext=False))
    recs = records(log)
    return log, recs, junk_pool([b for _t, b in recs]), health_only_config(tmp_path)


def labelled_stream(recs: list[tuple[float, bytes]], n_flood: int, seed: int = 3
                    ) -> tuple[list[tuple[float, bytes]], Counter[str]]:
    """The flight's frames, each followed by a copy every tenth (a duplicate) and preceded by its
    share of ``n_flood`` datagrams of ``labelled_flood``; first a HEARTBEAT of the stranger 42.
    (record time, datagram) in sending order, and how many of each counter class were sent."""
    pool = labelled_flood([b for _t, b in recs])
    rng = random.Random(seed)
    out = [(recs[0][0], stranger_heartbeat(42))]
    sent: Counter[str] = Counter(messages=1)
    per_frame, extra = divmod(n_flood, len(recs))
    for i, (t, frame) in enumerate(recs):
        for _ in range(per_frame + (i < extra)):
            cls, d = rng.choice(pool)
            out.append((t, d))
            sent[cls] += 1
        out.append((t, frame))
        sent["messages"] += 1
        if i % 10 == 5:
            out.append((t, frame))
            sent["duplicate"] += 1
    return out, sent


def _class_counts(c: LinkCounters) -> Counter[str]:
    return Counter({k: getattr(c, k) for k in ("messages", *(k for k, _ in DROP_CLASSES)) if getattr(c, k)})


def test_junk_interleaved_with_a_real_aircraft_is_counted_and_changes_no_alarm(tmp_path: Path) -> None:
    log, recs, _pool, cfg = _frozen_flight_and_junk(tmp_path)
    events: list = []
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], None, sinks=[events.append])
    link = mon.links[0]
    stream, sent = labelled_stream(recs, N_JUNK_FED)
    for t, d in stream:
        link.feed_datagram(d, ("127.0.0.1", 9), t)
    c = link.counters
    assert c.datagrams == len(stream) and _class_counts(c) == sent  # each datagram once, in its class
    assert c.by_sysid == {1: len(recs), 42: 1} and sorted(mon.router.aircraft) == [1]
    assert list(mon.router.not_diagnosed) == [42] and mon.stats.handle_errors == 0
    ref = replay(log, config=cfg).events
    assert faults([e.to_dict() for e in events]) == faults(ref) and faults(ref)


def test_a_flood_over_the_loopback_in_lock_step_is_counted_exactly(tmp_path: Path) -> None:
    """Real UDP through the socket and the batch reader, paced at 4x the flight's time, each chunk
    counted by the monitor before the next is sent: no datagram is dropped by the kernel, so
    every count is exact, whatever the machine's load."""
    log, recs, _pool, cfg = _frozen_flight_and_junk(tmp_path)
    events: list = []
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], None, sinks=[events.append])
    stream, sent = labelled_stream(recs, N_JUNK_FED)

    async def body() -> None:
        link = mon.links[0]
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        addr = ("127.0.0.1", link.local_address[1])
        t0, wall0 = stream[0][0], time.monotonic()
        # a chunk fills at most a quarter of the receive buffer the kernel granted (a stock kernel
        # grants 416 kB; a datagram of 280 bytes takes about 1.3 kB of it)
        step = max(16, min(CHUNK, link.rcvbuf // 4 // 1300))
        try:
            for k in range(0, len(stream), step):
                chunk = stream[k:k + step]
                ahead = wall0 + (chunk[0][0] - t0) / 4.0 - time.monotonic()
                if ahead > 0:
                    await asyncio.sleep(ahead)
                for _t, d in chunk:
                    s.sendto(d, addr)
                while link.counters.datagrams < k + len(chunk):  # lock-step: bounded by with_monitor's timeout
                    await asyncio.sleep(0.001)
        finally:
            s.close()
        await asyncio.sleep(0.1)

    asyncio.run(with_monitor(mon, body))
    c = mon.links[0].counters
    assert c.datagrams == len(stream) and _class_counts(c) == sent
    assert c.by_sysid == {1: len(recs), 42: 1} and sorted(mon.router.aircraft) == [1]
    ref = replay(log, config=cfg).events
    assert faults([e.to_dict() for e in events]) == faults(ref) and faults(ref)


def test_junk_flood_from_another_process_on_the_loopback(tmp_path: Path) -> None:
    log, recs, pool, cfg = _frozen_flight_and_junk(tmp_path)
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], tmp_path / "a.jsonl")
    sim: dict[str, UdpStreamer] = {}
    pool_file = tmp_path / "junk.bin"
    pool_file.write_bytes(b"".join(struct.pack("<H", len(j)) + j for j in pool))
    result = tmp_path / "sent.txt"

    async def body() -> None:
        port = mon.links[0].local_address[1]
        # the flood comes from its own process (an attacker or a broken radio does not share our GIL)
        proc = subprocess.Popen([sys.executable, "-c", FLOODER, str(pool_file), str(port), str(N_JUNK),
                                 str(FLOOD_S), str(result)])
        sim["s"] = UdpStreamer(recs, ("127.0.0.1", port), speed=4.0)
        try:
            await sim["s"].run()
            for _ in range(300):  # the flood ends by itself; bounded wait
                if proc.poll() is not None:
                    break
                await asyncio.sleep(0.05)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=5)
        await asyncio.sleep(0.5)  # let the monitor drain its socket

    asyncio.run(with_monitor(mon, body))
    c = mon.links[0].counters
    assert int(result.read_text().split()[0]) == N_JUNK
    real = c.by_sysid.get(1, 0)
    received_junk = c.datagrams - real
    print(f"blast: {received_junk} of {N_JUNK} junk datagrams and {real} of {len(recs)} real packets received; "
          f"{c.summary()}")  # measured, not asserted
    # how much of the blast the kernel lets through depends on the machine's load; that some got
    # in does not (the socket is bound before the flood starts and queues until it is full)
    assert received_junk > 0
    # every junk datagram the monitor got is counted as junk or an unknown message, and none
    # created an aircraft or reached a pipeline
    assert c.dropped + c.messages == c.datagrams and c.messages == real
    assert sorted(mon.router.aircraft) == [1]
    assert 0 < real <= len(recs) and mon.stats.handle_errors == 0
    # what was alarmed was alarmed for the aircraft only (its frames dropped in the blast may
    # change when; the alarms are compared exactly in the test above)
    assert {e["sysid"] for e in read_jsonl(tmp_path / "a.jsonl")} <= {1}

