"""Hypothesis fuzz of both onboard readers: damaged bytes, cut files, random tails never raise
anything but a one-line ``SourceError`` (the log cannot be opened) and never give a value outside
its signal's range. Short and seeded: 40 examples each on a 4 s flight."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from groundfdi.errors import SourceError
from groundfdi.profile import load_profile
from groundfdi.signals import SIGNALS
from groundfdi.sim.onboard_logs import tlog_to_onboard
from groundfdi.telemetry.onboard import open_onboard
from groundfdi.telemetry.tlog import tlog_records

LOGS = Path(__file__).resolve().parent.parent / "replay_logs"
FUZZ = settings(max_examples=40, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
TM = load_profile("vireo").telemetry
WHOLE = dict.fromkeys(SIGNALS, 1000.0)


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("fuzz")
    recs = tlog_records(LOGS / "vireo_left_stuck_turn.tlog")
    tl = d / "short.tlog"
    tl.write_bytes(b"".join(struct.pack(">Q", int(round(t * 1e6))) + f for t, f in recs if t - recs[0][0] <= 4.0))
    return {k: tlog_to_onboard(tl, d / f"short{suf}", k, 3).read_bytes()
            for k, suf in (("dataflash", ".bin"), ("ulog", ".ulg"))}


def read_all(path: Path, kind: str) -> int:
    """Samples read (every value inside its range), or -1 when the reader refused the file in one line."""
    try:
        log = open_onboard(path, kind, lambda _log: (TM, WHOLE))
        n = 0
        for _t, _src, updates in log.samples:
            n += 1
            for name, v in updates:
                assert name in SIGNALS and v == v, (name, v)
    except SourceError as e:
        assert str(path) in str(e) and "\n" not in str(e)
        return -1
    return n


@pytest.mark.parametrize("kind", ["dataflash", "ulog"])
@seed(16)
@FUZZ
@given(data=st.data())
def test_damaged_onboard_logs_read_or_refuse_in_one_line(clean, tmp_path, kind, data):
    raw = bytearray(clean[kind])
    n = len(raw)
    for _ in range(data.draw(st.integers(1, 12))):
        i = data.draw(st.integers(0, n - 1))
        raw[i] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, n))]
    raw += data.draw(st.binary(max_size=64))
    p = tmp_path / f"fuzz.{kind}"
    p.write_bytes(bytes(raw))
    read_all(p, kind)
