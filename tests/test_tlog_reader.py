"""The tlog reader on bad input: empty, truncated, corrupt, other dialects, garbage.

Every case must end without an exception and without hanging, and every
skipped byte or record must show up in ``ReadStats``.
"""

from __future__ import annotations

import random
import struct
import time
from pathlib import Path

import pytest
from flightgen import Flight, write_flight

from groundfdi.sim import T0_UNIX
from groundfdi.telemetry.encode import MavEmitter, TlogWriter
from groundfdi.telemetry.tlog import ReadStats, read_tlog


def split_records(data: bytes) -> list[bytes]:
    """Split a clean tlog into its records (timestamp + frame), independently of the reader."""
    out = []
    i = 0
    while i < len(data):
        magic = data[i + 8]
        if magic == 0xFD:
            flen = 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        else:
            assert magic == 0xFE
            flen = 8 + data[i + 9]
        out.append(data[i : i + 8 + flen])
        i += 8 + flen
    assert i == len(data)
    return out


def read(path: Path) -> tuple[list, ReadStats]:
    st = ReadStats()
    msgs = list(read_tlog(path, st))
    return msgs, st


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, list[bytes]]:
    p = write_flight(tmp_path_factory.mktemp("tlog") / "clean.tlog", Flight(duration=4.0, seed=3))
    data = p.read_bytes()
    return data, split_records(data)


def frames(msgs: list) -> list[bytes]:
    return [bytes(m.get_msgbuf()) for _, m in msgs]


def rec_frame(rec: bytes) -> bytes:
    return rec[8:]


def test_clean_log_reads_every_record(tmp_path: Path, clean: tuple[bytes, list[bytes]]) -> None:
    data, recs = clean
    p = tmp_path / "a.tlog"
    p.write_bytes(data)
    msgs, st = read(p)
    assert frames(msgs) == [rec_frame(r) for r in recs]
    assert [t for t, _ in msgs] == [struct.unpack(">Q", r[:8])[0] * 1e-6 for r in recs]
    assert st.records == len(recs)
    assert st.as_dict() == {"records": len(recs), "bad_crc": 0, "unknown_msgid": 0, "skipped_bytes": 0,
                            "truncated_tail": 0, "resyncs": 0}


def test_empty_file(tmp_path: Path) -> None:
    p = tmp_path / "empty.tlog"
    p.write_bytes(b"")
    msgs, st = read(p)
    assert msgs == []
    assert st.records == 0 and st.truncated_tail == 0 and st.skipped_bytes == 0


@pytest.mark.parametrize("n", [1, 5, 8])
def test_only_a_partial_record(tmp_path: Path, clean: tuple[bytes, list[bytes]], n: int) -> None:
    p = tmp_path / "partial.tlog"
    p.write_bytes(clean[1][0][:n])
    msgs, st = read(p)
    assert msgs == []
    assert st.records == 0
    assert st.truncated_tail + st.skipped_bytes > 0  # the partial record is accounted for


@pytest.mark.parametrize("cut", [3, 9, 12, 20])
def test_truncated_last_record(tmp_path: Path, clean: tuple[bytes, list[bytes]], cut: int) -> None:
    _, recs = clean
    p = tmp_path / "trunc.tlog"
    p.write_bytes(b"".join(recs[:-1]) + recs[-1][:cut])
    msgs, st = read(p)
    assert frames(msgs) == [rec_frame(r) for r in recs[:-1]]
    assert st.records == len(recs) - 1
    assert st.truncated_tail + st.skipped_bytes > 0


@pytest.mark.parametrize("seed", range(4))
def test_random_bytes_spliced_mid_file(tmp_path: Path, clean: tuple[bytes, list[bytes]], seed: int) -> None:
    _, recs = clean
    rng = random.Random(seed)
    k = rng.randrange(10, len(recs) - 10)
    junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 600)))
    p = tmp_path / "junk.tlog"
    p.write_bytes(b"".join(recs[:k]) + junk + b"".join(recs[k:]))
    msgs, st = read(p)
    # every real record before and after the junk is recovered, the junk alone is skipped
    assert frames(msgs) == [rec_frame(r) for r in recs]
    assert st.records == len(recs)
    assert st.skipped_bytes == len(junk)
    assert st.resyncs >= 1


def test_random_bytes_overwriting_records(tmp_path: Path, clean: tuple[bytes, list[bytes]]) -> None:
    data, recs = clean
    starts = [0]
    for r in recs:
        starts.append(starts[-1] + len(r))
    a = starts[50] + 20  # from inside record 50 ...
    b = starts[60] + 5  # ... to inside record 60
    rng = random.Random(7)
    bad = bytearray(data)
    bad[a:b] = bytes(rng.randrange(256) for _ in range(b - a))
    p = tmp_path / "over.tlog"
    p.write_bytes(bytes(bad))
    msgs, st = read(p)
    assert frames(msgs) == [rec_frame(r) for r in recs[:50] + recs[61:]]
    assert st.skipped_bytes == starts[61] - starts[50]


def test_wrong_crc_drops_one_record(tmp_path: Path, clean: tuple[bytes, list[bytes]]) -> None:
    _, recs = clean
    k = 30
    bad = bytearray(recs[k])
    bad[-3] ^= 0x5A  # last payload byte
    p = tmp_path / "crc.tlog"
    p.write_bytes(b"".join(recs[:k]) + bytes(bad) + b"".join(recs[k + 1 :]))
    msgs, st = read(p)
    assert frames(msgs) == [rec_frame(r) for r in recs[:k] + recs[k + 1 :]]
    assert st.bad_crc == 1
    assert st.skipped_bytes == len(recs[k])


def _unknown_frame(msgid: int, payload: bytes, sysid: int = 1) -> bytes:
    """A MAVLink 2 frame of a message id the ardupilotmega dialect does not know."""
    hdr = bytes([0xFD, len(payload), 0, 0, 9, sysid, 1]) + msgid.to_bytes(3, "little")
    return hdr + payload + b"\x12\x34"  # the CRC cannot be checked without the dialect's crc_extra


def test_other_dialect_message_is_skipped_and_counted(tmp_path: Path, clean: tuple[bytes, list[bytes]]) -> None:
    _, recs = clean
    k = 20
    other = recs[k][:8] + _unknown_frame(42_999, b"other dialect")
    p = tmp_path / "dialect.tlog"
    p.write_bytes(b"".join(recs[:k]) + other + b"".join(recs[k:]) + other)
    msgs, st = read(p)
    assert st.unknown_msgid == 2
    assert frames(msgs) == [rec_frame(r) for r in recs]  # not yielded, nothing else lost
    assert st.records == len(recs)
    assert st.bad_crc == 0 and st.skipped_bytes == 0


def test_garbage_only_file(tmp_path: Path) -> None:
    rng = random.Random(11)
    data = bytes(rng.randrange(256) for _ in range(200_000))
    p = tmp_path / "garbage.tlog"
    p.write_bytes(data)
    t0 = time.perf_counter()
    msgs, st = read(p)
    assert time.perf_counter() - t0 < 5.0
    assert msgs == []
    assert st.records == 0
    assert st.skipped_bytes + 8 >= len(data) - 300  # (nearly) all of it is counted as skipped


@pytest.mark.parametrize("fill", [b"\xfd", b"\xfe", b"\xfd\xfe", b"\x00\xfd"])
def test_run_of_magic_bytes_is_skipped(tmp_path: Path, clean: tuple[bytes, list[bytes]], fill: bytes) -> None:
    _, recs = clean
    junk = fill * (60_000 // len(fill))
    p = tmp_path / "magic.tlog"
    p.write_bytes(b"".join(recs[:5]) + junk + b"".join(recs[5:]))
    msgs, st = read(p)
    assert frames(msgs) == [rec_frame(r) for r in recs]
    assert st.skipped_bytes == len(junk)


def test_resync_time_is_linear_in_the_corrupt_region(tmp_path: Path, clean: tuple[bytes, list[bytes]]) -> None:
    """A long corrupt region with one kind of start-of-frame byte must not take quadratic time
    (searching the whole rest of the file for the other magic at every candidate did)."""
    _, recs = clean
    junk = (b"\x00" * 63 + b"\xfd") * (6_000_000 // 64)
    p = tmp_path / "sparse_magic.tlog"
    p.write_bytes(b"".join(recs[:5]) + junk + b"".join(recs[5:]))
    t0 = time.perf_counter()
    msgs, st = read(p)
    assert time.perf_counter() - t0 < 2.0  # ~0.1 s linear, ~10 s quadratic
    assert frames(msgs) == [rec_frame(r) for r in recs]
    assert st.skipped_bytes == len(junk)


def test_corrupt_timestamp_of_first_record(tmp_path: Path, clean: tuple[bytes, list[bytes]]) -> None:
    """A flipped high bit in the first timestamp (still a plausible date) must not lose the log."""
    _, recs = clean
    first = bytearray(recs[0])
    first[1] ^= 0x01  # +2^48 µs: about nine years later
    p = tmp_path / "ts0.tlog"
    p.write_bytes(bytes(first) + b"".join(recs[1:]))
    msgs, st = read(p)
    assert frames(msgs)[-(len(recs) - 1):] == [rec_frame(r) for r in recs[1:]]
    assert st.records >= len(recs) - 1


def test_timestamp_jump_mid_file_skips_only_that_record(tmp_path: Path, clean: tuple[bytes, list[bytes]]) -> None:
    _, recs = clean
    k = 40
    bad = bytearray(recs[k])
    bad[1] ^= 0x01
    p = tmp_path / "tsk.tlog"
    p.write_bytes(b"".join(recs[:k]) + bytes(bad) + b"".join(recs[k + 1 :]))
    msgs, st = read(p)
    assert frames(msgs) == [rec_frame(r) for r in recs[:k] + recs[k + 1 :]]
    assert st.skipped_bytes == len(recs[k])


def test_mavlink1_and_signed_mavlink2_records(tmp_path: Path) -> None:
    buf = tmp_path / "mixed.tlog"
    with open(buf, "wb") as f:
        w = TlogWriter(f)
        v1 = MavEmitter(w, sysid=1, mavlink1=True)
        signed = MavEmitter(w, sysid=2, signing_key=b"k" * 32)
        plain = MavEmitter(w, sysid=3)
        for i in range(50):
            t = T0_UNIX + 0.04 * i
            for e in (v1, signed, plain):
                e.attitude(t, 10.0 + 0.04 * i, 0.1, 0.02, 1.0, 0.0, 0.0, 0.0)
    raw = buf.read_bytes()
    recs = split_records(raw)
    assert {r[8] for r in recs[0::3]} == {0xFE}  # sysid 1 really wrote MAVLink 1
    assert all(r[10] & 1 for r in recs[1::3])  # sysid 2 really signed
    msgs, st = read(buf)
    assert st.records == 150 and st.skipped_bytes == 0 and st.bad_crc == 0
    assert [m.get_srcSystem() for _, m in msgs] == [1, 2, 3] * 50
    assert all(abs(m.roll - 0.1) < 1e-6 for _, m in msgs)


def test_reader_is_lazy(tmp_path: Path, clean: tuple[bytes, list[bytes]]) -> None:
    p = tmp_path / "lazy.tlog"
    p.write_bytes(clean[0])
    it = read_tlog(p)
    t, m = next(it)
    assert t == pytest.approx(T0_UNIX, abs=1.0)
    assert m.get_type() == "HEARTBEAT"
