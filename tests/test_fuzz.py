"""Hypothesis fuzz of the tlog reader, of replay on a corrupted log, and of the decoder.

Bounded: about 200 examples each, no deadline, the file well under 20 s.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

import pytest
from flightgen import Flight, write_flight
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from groundfdi.aircraft import Aircraft
from groundfdi.events import FAULTS
from groundfdi.profile import load_profile
from groundfdi.replay import replay
from groundfdi.signals import SIGNALS, in_range
from groundfdi.telemetry.tlog import ReadStats, read_tlog

FUZZ = settings(max_examples=200, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

PROFILE = """
[airframe]
name = "fuzzwing"
stall_speed = 25.0

[telemetry]
imu = ["HIGHRES_IMU", "SCALED_IMU", "SCALED_IMU2", "RAW_IMU"]
throttle_servo = { channel = 3, trim_us = 1000.0, us_per_deg = 10.0, sign = 1 }
elevon_left = { channel = 1, trim_us = 1500.0, us_per_deg = 10.0, sign = 1 }
elevon_right = { channel = 2, trim_us = 1500.0, us_per_deg = 8.0, sign = -1 }

[pipelines]
run = ["health"]
"""


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("fuzz")
    prof = d / "fuzzwing.toml"
    prof.write_text(PROFILE)
    log = write_flight(d / "clean.tlog", Flight(duration=8.0, rate=10.0, seed=4))
    return {"dir": d, "profile": str(prof), "log": log.read_bytes(), "loaded": load_profile(prof)}


# ------------------------------------------------------------- (a) reader


def _read(path: Path) -> tuple[list[Any], ReadStats]:
    stats = ReadStats()
    return list(read_tlog(path, stats)), stats


@FUZZ
@given(data=st.binary(max_size=4000))
def test_arbitrary_bytes_as_a_tlog(work: dict[str, Any], data: bytes) -> None:
    p = work["dir"] / "arb.tlog"
    p.write_bytes(data)
    msgs, stats = _read(p)
    assert stats.records == len(msgs)
    assert 0 <= stats.skipped_bytes <= len(data)
    for t, m in msgs:
        assert math.isfinite(t)
        assert not m.get_type().startswith("UNKNOWN")


@FUZZ
@given(prefix=st.integers(0, 40), data=st.binary(max_size=3000))
def test_valid_records_then_arbitrary_bytes(work: dict[str, Any], prefix: int, data: bytes) -> None:
    """A real start (valid timestamps, so the reader's plausibility window is set) then junk."""
    log = work["log"]
    cut = 0
    for _ in range(prefix):  # the first ``prefix`` whole records of the clean log
        flen = 12 + log[cut + 9] + (13 if log[cut + 10] & 1 else 0)
        cut += 8 + flen
    p = work["dir"] / "pre.tlog"
    p.write_bytes(log[:cut] + data)
    msgs, stats = _read(p)
    assert stats.records == len(msgs) >= max(prefix - 1, 0)  # at most the last may be eaten by junk
    assert stats.skipped_bytes <= len(data) + 300


# -------------------------------------------------- (b) replay on corruption

corruption = st.lists(
    st.one_of(
        st.tuples(st.just("set"), st.floats(0, 1, exclude_max=True), st.integers(0, 255)),
        st.tuples(st.just("flip"), st.floats(0, 1, exclude_max=True), st.integers(0, 7)),
        st.tuples(st.just("cut"), st.floats(0, 1, exclude_max=True), st.integers(1, 200)),
        st.tuples(st.just("junk"), st.floats(0, 1, exclude_max=True), st.binary(min_size=1, max_size=200)),
    ),
    min_size=1,
    max_size=25,
)


def _corrupt(data: bytes, ops: list[tuple[str, float, Any]]) -> bytes:
    b = bytearray(data)
    for kind, where, arg in ops:
        i = int(where * len(b))
        if kind == "set":
            b[i] = arg
        elif kind == "flip":
            b[i] ^= 1 << arg
        elif kind == "cut":
            del b[i : i + arg]
        else:
            b[i:i] = arg
        if not b:
            break
    return bytes(b)


@settings(FUZZ, max_examples=150)  # a replay each: ~25 ms
@given(ops=corruption)
def test_corrupted_fault_free_log_raises_no_fault_alarm(work: dict[str, Any], ops: list) -> None:
    p = work["dir"] / "corrupt.tlog"
    p.write_bytes(_corrupt(work["log"], ops))
    res = replay(p, airframe=work["profile"])
    rep = res.report
    assert rep["messages"] == rep["read_stats"]["records"]
    bad = [e for e in res.events if e["fault"] in FAULTS and e["severity"] in ("critical", "warning")]
    assert bad == []
    for ac in rep["aircraft"]:
        assert ac["link"]["pipeline_errors"] == 0
        assert ac["sysid"] == 1  # corruption never invents an aircraft (CRC-checked frames only)


# --------------------------------------------------------- (c) the decoder

CONTRACT = ["ATTITUDE", "VFR_HUD", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "HIGHRES_IMU", "SCALED_IMU",
            "SCALED_IMU2", "RAW_IMU", "RPM", "EFI_STATUS", "ESC_TELEMETRY_1_TO_4", "AOA_SSA",
            "SERVO_OUTPUT_RAW", "NAV_CONTROLLER_OUTPUT", "SCALED_PRESSURE", "AIRSPEED", "WIND"]
_INT_RANGE = {
    "int8_t": (-(2**7), 2**7 - 1), "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1), "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1), "uint64_t": (0, 2**64 - 1),
}
_F32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
wild_float = st.one_of(
    st.floats(width=32),  # includes NaN, +-inf and the float32 extremes
    st.sampled_from([math.nan, math.inf, -math.inf, _F32_MAX, -_F32_MAX, 0.0, -0.0, 1e-45]),
    st.floats(-200.0, 200.0, width=32),  # plausible values too, so some are stored
)


def _field(tp: str) -> st.SearchStrategy:
    if tp in ("float", "double"):
        return wild_float
    if tp == "char":
        return st.binary(max_size=1)
    lo, hi = _INT_RANGE[tp]
    return st.one_of(st.integers(lo, hi), st.sampled_from([lo, hi]), st.integers(max(lo, 0), min(hi, 3000)))


def _msg_strategy(name: str) -> st.SearchStrategy:
    cls = mavlink2.mavlink_map[getattr(mavlink2, f"MAVLINK_MSG_ID_{name}")]
    fields = []
    for tp, n in zip(cls.fieldtypes, cls.array_lengths, strict=True):
        fields.append(st.lists(_field(tp), min_size=n, max_size=n) if n else _field(tp))
    return st.tuples(st.just(cls), *fields)


messages = st.lists(
    st.tuples(st.one_of(*[_msg_strategy(n) for n in CONTRACT]), st.floats(0.0, 5.0)),
    min_size=1, max_size=25,
)


@FUZZ
@given(seq=messages)
def test_decoder_never_throws_nor_stores_out_of_range(work: dict[str, Any], seq: list) -> None:
    ac = Aircraft(1, work["loaded"])
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mavlink2.MAVLink(None)
    captured: list[tuple[str, float]] = []

    def capture(fn: Any) -> Any:
        def wrapped(m: Any, t: float) -> Any:
            out = fn(m, t)
            captured.extend(out)
            return out
        return wrapped

    ac.decoder.handlers = {k: capture(v) for k, v in ac.decoder.handlers.items()}
    recv = 1_800_000_000.0
    for (cls, *vals), dt in seq:
        wire = cls(*vals).pack(mav)
        msg = parser.decode(bytearray(wire))  # what the wire really carries (float32, NaN, ...)
        recv += dt
        before = dict(ac.sig.rejected)
        captured.clear()
        ac.handle(msg, recv, recv - 1_800_000_000.0)
        for name, v in ac.sig.value.items():
            assert in_range(name, v), (name, v)
        bad: dict[str, int] = {}
        for name, v in captured:
            assert name in SIGNALS
            if not in_range(name, v):
                bad[name] = bad.get(name, 0) + 1
        delta = {k: n - before.get(k, 0) for k, n in ac.sig.rejected.items() if n != before.get(k, 0)}
        assert delta == bad  # exactly the refused values are counted
        good = {}
        for name, v in captured:
            if in_range(name, v):
                good[name] = v
        for name, v in good.items():
            assert ac.sig.value[name] == v  # the last plausible value of this message is stored
    assert ac.link.pipeline_errors == 0  # no pipeline threw on what was stored
