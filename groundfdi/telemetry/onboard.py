"""Onboard logs (ArduPilot DataFlash ``.bin``, PX4 ULog ``.ulg``): what both readers share.

An onboard log is read into an ``OnboardLog``: the same SI signals (``groundfdi.signals``) on the
same time base (the autopilot's boot clock, seconds) as the MAVLink decoder produces, as a
time-ordered stream of ``(t_boot, source, updates)``, ``source`` naming the message or topic
(``"ARSP"``, ``"airspeed"``) as a MAVLink message type names it for the rate gate and the report.
Each format's reader has ONE mapping table (``dataflash.TABLE``, ``ulog.TABLE``: message or topic
field -> signal, unit conversion; docs/telemetry.md shows both beside the MAVLink table).

What is shared here:

- the format, chosen by content (``sniff``): ULog starts with ``ULOG_MAGIC``, DataFlash with the
  FMT record's header ``DATAFLASH_MAGIC``; a ``.tlog`` is a tlog only when it is neither;
- ``Sources``: several messages feeding one signal (ARSP then ASP2; POS then GPS altitude) are
  chosen as the MAVLink decoder chooses: a less preferred one only while the preferred ones have
  been silent for ``decode.FALLBACK_S``;
- ``Decimator``: onboard logs carry sensors at their own rate (IMU 25-400 Hz); each source is
  thinned to the highest rate one of the profile's pipelines was designed for
  (``Pipeline.design_rates_hz``; docs/telemetry.md "Onboard logs: rates");
- ``servo_map_from_params``: a control surface map from the log's servo parameters where the
  profile leaves it open.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import isa_density
from ..errors import SourceError
from .decode import FALLBACK_S
from .mapping import ServoMap, TelemetryMap

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_MAGIC = b"\xa3\x95\x80"
#: an onboard source feeding only signals no pipeline declares a design rate for is thinned to this
DEFAULT_MAX_HZ = 50.0

Updates = list[tuple[str, float]]
Sample = tuple[float, str, Updates]


class OnboardError(SourceError):
    """An onboard log that cannot be read at all (the message names the file and says why)."""


def sniff(path: str | Path) -> str | None:
    """``"ulog"``, ``"dataflash"`` or None (not an onboard log), from the file's first bytes."""
    p = Path(path)
    if not p.is_file():
        return None
    with p.open("rb") as f:
        head = f.read(8)
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(DATAFLASH_MAGIC):
        return "dataflash"
    return None


@dataclass
class OnboardLog:
    """One onboard log, read: what it is and its samples (consumed once, in time order)."""

    path: str
    format: str  # "DataFlash" | "ULog"
    autopilot: str  # "ArduPilot" | "PX4"
    sysid: int
    mav_type: str | None  # MAV_TYPE name (FIXED_WING, QUADROTOR, ...), None when the log does not say
    vehicle: str  # the firmware's own words ("ArduPlane V4.5.7"), or ""
    start_s: float  # boot time of the log's first record: the report's t = 0
    samples: Iterable[Sample]
    params: dict[str, float] = field(default_factory=dict)
    #: signal -> "MESSAGE.Field" (or "topic.field") that fed it: filled as the samples are consumed
    fed: dict[str, str] = field(default_factory=dict)
    #: parameters the reader used where the profile leaves a value open: name -> what it set
    params_used: dict[str, str] = field(default_factory=dict)
    stats: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """The report's ``onboard`` block."""
        return {"format": self.format, "autopilot": self.autopilot, "vehicle": self.vehicle,
                "sysid": self.sysid, "mav_type": self.mav_type,
                "signals": dict(sorted(self.fed.items())), "params_used": dict(sorted(self.params_used.items())),
                "read_stats": dict(self.stats)}


class Sources:
    """Which of several sources of one signal may feed it now (the MAVLink decoder's rule)."""

    def __init__(self, order: dict[str, list[str]]) -> None:
        self.prio = {(sig, src): i for sig, srcs in order.items() for i, src in enumerate(srcs)}
        self.seen: dict[tuple[str, int], float] = {}

    def allow(self, signal: str, source: str, t: float) -> bool:
        prio = self.prio.get((signal, source))
        if prio is None:
            return True
        self.seen[(signal, prio)] = t
        for better in range(prio):
            ts = self.seen.get((signal, better))
            if ts is not None and t - ts <= FALLBACK_S:
                return False
        return True


class Decimator:
    """Thins each source to its target rate (``max_hz[source]``; a source not listed is kept whole).

    The kept samples follow a grid of the target interval: a sample is kept when it is no more
    than half an interval before the next grid point, which then moves one interval on (or half
    an interval past the sample, after a gap). A faster stream comes out at the target rate, a
    stream at the target rate keeps every sample whatever its jitter (below half an interval)."""

    def __init__(self, max_hz: dict[str, float]) -> None:
        self.dt = {k: 1.0 / hz for k, hz in max_hz.items() if hz > 0}
        self.due: dict[str, float] = {}
        self.dropped = 0

    def keep(self, source: str, t: float) -> bool:
        dt = self.dt.get(source)
        if dt is None:
            return True
        due = self.due.get(source)
        if due is None:
            self.due[source] = t + dt
            return True
        if t < due - 0.5 * dt:
            self.dropped += 1
            return False
        self.due[source] = max(due + dt, t + 0.5 * dt)
        return True


def source_rates(feeds: dict[str, Iterable[str]], design_hz: dict[str, float]) -> dict[str, float]:
    """Target rate per source: the highest design rate of the signals it feeds (``DEFAULT_MAX_HZ``
    for a source feeding none with a design rate)."""
    out = {}
    for src, sigs in feeds.items():
        rates = [design_hz[s] for s in sigs if s in design_hz]
        out[src] = max(rates) if rates else DEFAULT_MAX_HZ
    return out


def servo_map_from_params(channel: int, trim_us: float | None, reversed_: bool,
                          base: ServoMap | None) -> ServoMap:
    """A surface map for ``channel``: the profile's ``base`` where it gives one (its numbers win),
    else the log's trim and direction with ``ServoMap``'s default µs per degree."""
    if base is not None:
        return base
    sm = ServoMap(channel=channel)
    if trim_us is not None:
        sm.trim_us = float(trim_us)
    if reversed_:
        sm.sign = -1
    return sm


def timed_stream(per_source: Iterator[Sample], decimator: Decimator, sources: Sources,
                 log: OnboardLog, names: dict[tuple[str, str], str]) -> Iterator[Sample]:
    """The samples of ``per_source`` thinned by ``decimator`` and filtered by ``sources``; records
    in ``log.fed`` which field fed which signal (``names``: (source, signal) -> "SRC.Field")."""
    counts: dict[tuple[str, str], int] = {}
    keep, allow = decimator.keep, sources.allow
    try:
        for t, src, updates in per_source:
            if not keep(src, t):
                continue
            out = [(s, v) for s, v in updates if allow(s, src, t)]
            if not out:
                continue
            alt = None
            for s, v in out:
                k = (s, src)
                counts[k] = counts.get(k, 0) + 1
                if s == "alt":
                    alt = v
            if alt is not None:  # ISA density from the altitude, as the MAVLink decoder
                out.append(("rho", isa_density(alt)))
            yield t, src, out
    finally:
        log.stats["decimated"] = decimator.dropped
        log.fed.update(_fed(counts, names))


def _fed(counts: dict[tuple[str, str], int], names: dict[tuple[str, str], str]) -> dict[str, str]:
    """signal -> the field that fed most of its samples (the others, with their counts, after it)."""
    by_sig: dict[str, list[tuple[int, str]]] = {}
    for (s, src), n in counts.items():
        by_sig.setdefault(s, []).append((n, names.get((src, s), src)))
    out = {}
    for s, lst in by_sig.items():
        lst.sort(key=lambda x: (-x[0], x[1]))
        out[s] = lst[0][1] + "".join(f" (also {name}: {n} samples)" for n, name in lst[1:])
    return out


#: what an onboard reader needs from the aircraft the log is of: its telemetry map and design rates,
#: or None when it is not diagnosed (then no sample is read)
Configure = Callable[["OnboardLog"], "tuple[TelemetryMap, dict[str, float]] | None"]


def open_onboard(path: str | Path, kind: str, configure: Configure) -> OnboardLog:
    """Open an onboard log of format ``kind`` (``sniff``); ``configure`` is asked, once the log's
    header says which aircraft it is, for the profile's telemetry map and design rates."""
    if kind == "dataflash":
        from .dataflash import read_dataflash as read
    elif kind == "ulog":
        from .ulog import read_ulog as read
    else:
        raise OnboardError(f"{path}: not an onboard log")
    return read(path, configure)


@dataclass
class Topic:
    """One message's or topic's samples, read whole: times, SI values, which field fed each signal."""

    t: np.ndarray  # boot time, s
    signals: list[str]
    fields: dict[str, str]  # signal -> "MESSAGE.Field"
    values: np.ndarray  # one column per signal
    order: np.ndarray | None = None  # position in the log (DataFlash: file offset) to merge by, else t


def merge(topics: dict[str, Topic]) -> Iterator[Sample]:
    """Every topic's samples in log order (``order``, else time; a stable sort: equal keys keep the
    topics' order); a NaN value (the log's "no value") is left out of its sample."""
    if not topics:
        return
    names = list(topics)
    keys = np.concatenate([tp.order if tp.order is not None else tp.t for tp in topics.values()])
    t = np.concatenate([tp.t for tp in topics.values()])
    src = np.concatenate([np.full(tp.t.size, i) for i, tp in enumerate(topics.values())])
    row = np.concatenate([np.arange(tp.t.size) for tp in topics.values()])
    order = np.argsort(keys, kind="stable")
    rows = []
    for tp in topics.values():
        nan = bool(np.isnan(tp.values).any())
        rows.append([[(s, v) for s, v in zip(tp.signals, r, strict=True) if not nan or v == v]
                     for r in tp.values.tolist()])
    for tt, si, ri in zip(t[order].tolist(), src[order].tolist(), row[order].tolist(), strict=True):
        u = rows[si][ri]
        if u:
            yield tt, names[si], u
