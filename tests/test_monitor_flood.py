"""A flood of random junk and malformed MAVLink on the monitor's UDP port, interleaved with
a real aircraft: no crash, the aircraft's alarms unchanged, the junk counted.

Two tests: the datagrams fed to the link by hand, interleaved in a fixed order (every count is
exact and the alarms are those of the clean replay, however fast the machine); and a real blast
from another process on the loopback, where the kernel drops what the monitor cannot take, so
only what the code guarantees is asserted (no crash, no aircraft made of junk, every datagram
received classified), never how much got through."""

from __future__ import annotations

import asyncio
import random
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

from flightgen import Flight, write_flight
from floodgen import FLOODER, junk_pool
from test_monitor import faults, health_only_config, records, with_monitor

from groundfdi.monitor.daemon import Monitor
from groundfdi.monitor.demo import UdpStreamer
from groundfdi.replay import replay
from groundfdi.sinks import read_jsonl

N_JUNK = 100_000
N_JUNK_FED = 40_000  # interleaved by hand with the real flight's frames
FLOOD_S = 0.0  # 0: one blast as fast as the loopback takes it; > 0: spread over this many seconds


def _frozen_flight_and_junk(tmp_path: Path) -> tuple[Path, list, list[bytes], Any]:
    """A short flight whose pitot freezes at 4 s, its records, a junk pool made from them, a config."""
    log = write_flight(tmp_path / "frozen.tlog", Flight(duration=14.0, freeze_airspeed_at=4.0,
                                                       gcs_statustext=False))
    recs = records(log)
    return log, recs, junk_pool([b for _t, b in recs]), health_only_config(tmp_path)


def test_junk_interleaved_with_a_real_aircraft_is_counted_and_changes_no_alarm(tmp_path: Path) -> None:
    log, recs, pool, cfg = _frozen_flight_and_junk(tmp_path)
    events: list = []
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], None, sinks=[events.append])
    link = mon.links[0]
    rng = random.Random(3)
    per_frame, extra = divmod(N_JUNK_FED, len(recs))
    for i, (t, frame) in enumerate(recs):
        for _ in range(per_frame + (i < extra)):
            link.feed_datagram(rng.choice(pool), ("127.0.0.1", 9), t)
        link.feed_datagram(frame, ("127.0.0.1", 5), t)
    c = link.counters
    assert c.datagrams == N_JUNK_FED + len(recs)
    assert c.messages == len(recs) and c.by_sysid.get(1, 0) == len(recs)
    assert c.dropped == N_JUNK_FED  # every junk datagram counted, once
    assert sorted(mon.router.aircraft) == [1] and mon.stats.handle_errors == 0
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

