"""What a link lets in, from the frame headers (``monitor/ingest.py``): whole frames only, the
system-id allow-list (strangers sampled until listed, ground stations learned), the batch
prefilter agreeing with the per-datagram rule."""

from __future__ import annotations

import asyncio
import random
import socket
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from floodgen import foreign_frames, junk_pool, labelled_flood, stranger_heartbeat
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from test_monitor import health_only_config, with_monitor

from groundfdi.monitor.daemon import Monitor
from groundfdi.monitor.ingest import (
    DROP_CLASSES,
    KNOWN_MSGIDS,
    STRANGER_SAMPLE_S,
    frame_len,
    frame_spans,
    header,
    prefilter,
)
from groundfdi.monitor.mmsg import MmsgReader


def _frames(sysid: int, n: int, compid: int = 1) -> list[bytes]:
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out = []
    for i in range(n):
        mav.seq = i % 256  # as a sender's send() advances it
        out.append(bytes(mavlink2.MAVLink_attitude_message(i * 20, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav)))
    return out


def test_a_datagram_is_whole_frames_or_junk() -> None:
    a, b = _frames(1, 2)
    assert frame_spans(a + b) == [(0, len(a)), (len(a), len(a) + len(b))]
    assert frame_spans(a + b[:-1]) is None and frame_spans(b"\x00" + a) is None and frame_spans(a + b"\x00") is None
    assert frame_len(a, 0) == len(a) and frame_len(b"\x00" + a, 0) == 0


def test_the_batch_prefilter_keeps_exactly_what_may_hold_a_frame(tmp_path: Path) -> None:
    """Every datagram the batch rule calls junk is junk by the per-datagram rule, and the other way
    round; the ones it calls foreign are frames of a listed stranger."""
    real = _frames(1, 250) + foreign_frames(_frames(1, 250), sysids=(42,), n=50)
    pool = junk_pool(real) + real
    rng = random.Random(1)
    batch = [rng.choice(pool) for _ in range(1024)]
    mon = Monitor(health_only_config(tmp_path), [], [], None)
    mon.router.not_diagnosed[42] = "FIXED_WING"
    heads = np.zeros((len(batch), 10), dtype=np.uint8)
    for i, d in enumerate(batch):
        heads[i, :min(10, len(d))] = np.frombuffer(d[:10], dtype=np.uint8)
    lens = np.array([len(d) for d in batch])
    keep, junk, foreign = prefilter(heads, lens, mon.admission)
    fits = [i for i, d in enumerate(batch) if 0 < frame_len(d, 0) <= len(d)]  # its first header fits
    admitted = {1, 2, 3, 254, 255}

    def sure_foreign(d: bytes) -> bool:  # one frame of a listed stranger, or a stranger's unknown message id
        sysid, _c, _s, msgid, _signed, _p = header(d)
        return frame_len(d, 0) == len(d) and sysid not in admitted and (sysid == 42 or msgid not in KNOWN_MSGIDS)

    listed = [i for i in fits if sure_foreign(batch[i])]
    assert junk == len(batch) - len(fits) and foreign == len(listed) and foreign > 0 and junk > 0
    assert sorted(keep.tolist()) == sorted(set(fits) - set(listed))
    # no datagram of whole frames is thrown away as junk
    assert {i for i, d in enumerate(batch) if frame_spans(d) is not None} <= set(fits)


def test_a_stranger_is_sampled_until_listed_and_a_ground_station_learned(tmp_path: Path) -> None:
    mon = Monitor(health_only_config(tmp_path), ["udpin:127.0.0.1:0"], [], None)
    link = mon.links[0]
    # sys42 without a HEARTBEAT: one frame a second reaches the router, which lists it after 3 s
    for i, f in enumerate(_frames(42, 250)):
        link.feed_datagram(f, ("127.0.0.1", 9), 100.0 + i * 0.02)
    c = link.counters
    assert 42 in mon.router.not_diagnosed and sorted(mon.router.aircraft) == []
    passed = c.by_sysid[42]
    assert 3 <= passed <= 3.0 / STRANGER_SAMPLE_S + 2 and c.foreign == 250 - passed
    for i, f in enumerate(_frames(42, 100)):  # listed: nothing more gets through
        link.feed_datagram(f, ("127.0.0.1", 9), 200.0 + i)
    assert c.by_sysid[42] == passed and c.foreign == 350 - passed
    # a ground station not in gcs_sysids: its HEARTBEAT gets through, then all of it does
    mav = mavlink2.MAVLink(None, srcSystem=250, srcComponent=190)
    hb = bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav))
    link.feed_datagram(hb, ("127.0.0.1", 8), 300.0)
    assert 250 in mon.router.gcs
    texts = [bytes(mavlink2.MAVLink_statustext_message(6, f"gcs {i}".encode()).pack(mav)) for i in range(20)]
    for t in texts:
        link.feed_datagram(t, ("127.0.0.1", 8), 300.5)
    assert c.by_sysid[250] == 21
    # a HEARTBEAT lists a stranger at once
    link.feed_datagram(stranger_heartbeat(77), ("127.0.0.1", 7), 301.0)
    assert 77 in mon.router.not_diagnosed and c.by_sysid[77] == 1


@pytest.mark.parametrize("batch", [True, False], ids=["recvmmsg", "recvmsg"])
def test_both_udp_readers_count_each_class_exactly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                   batch: bool) -> None:
    """The batch reader (Linux) and the one-datagram-a-call fallback classify alike."""
    if batch and not MmsgReader.available():
        pytest.skip("recvmmsg is Linux only")
    if not batch:
        monkeypatch.setattr(MmsgReader, "available", staticmethod(lambda: False))
    real = _frames(1, 250)
    # real[1:6] again: duplicates (the first packet of a sender is remembered only once its seq
    # has advanced: aircraft.RecentPackets)
    sent = [stranger_heartbeat(42)] + [d for _c, d in labelled_flood(real)] + real[:50] + real[1:6]
    want = Counter(messages=1 + 50, duplicate=5)
    for cls, _d in labelled_flood(real):
        want[cls] += 1
    mon = Monitor(health_only_config(tmp_path), ["udpin:127.0.0.1:0"], [], None)

    async def body() -> None:
        link = mon.links[0]
        assert (link._transport.batch is not None) is batch
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for k in range(0, len(sent), 50):
            for d in sent[k:k + 50]:
                s.sendto(d, ("127.0.0.1", link.local_address[1]))
            while link.counters.datagrams < min(k + 50, len(sent)):  # lock-step, bounded by with_monitor
                await asyncio.sleep(0.001)
        s.close()

    asyncio.run(with_monitor(mon, body))
    c = mon.links[0].counters
    got = Counter({k: getattr(c, k) for k in ("messages", *(k for k, _ in DROP_CLASSES)) if getattr(c, k)})
    assert c.datagrams == len(sent) and got == want
