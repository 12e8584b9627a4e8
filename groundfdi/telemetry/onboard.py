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
- ``prepare``: several messages feeding one signal (ARSP then ASP2; POS then GPS altitude) are
  chosen as the MAVLink decoder chooses: a less preferred one only while the preferred ones have
  been silent for ``decode.FALLBACK_S``; the ISA density comes with each altitude; all on whole
  arrays (both readers read a log whole into one ``Topic`` per message), then merged in log order
  into ``columns.Columns`` (range checks per column, rejections counted also in thinned samples),
  which ``column_feed`` feeds to the aircraft;
- ``Decimator``: onboard logs carry sensors at their own rate (IMU 25-400 Hz); each source is
  thinned to the highest rate one of the profile's pipelines was designed for
  (``Pipeline.design_rates_hz``; docs/telemetry.md "Onboard logs: rates");
- ``servo_map_from_params``: a control surface map from the log's servo parameters where the
  profile leaves it open.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import isa_density
from ..errors import SourceError
from .columns import Columns, Sample, Topic, build, in_order
from .decode import FALLBACK_S
from .mapping import ServoMap, TelemetryMap

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_MAGIC = b"\xa3\x95\x80"
#: an onboard source feeding only signals no pipeline declares a design rate for is thinned to this
DEFAULT_MAX_HZ = 50.0

#: logged parameters the report lists (what the airspeed and surfaces were set up with), used or not:
#: ARSPD_RATIO is already applied in ArduPilot's ARSP.Airspeed, so it is shown, never applied again
REPORTED_PARAMS = ("ARSPD_", "SERVO", "ASPD_", "PWM_MAIN_", "PWM_AUX_", "SYSID_THISMAV", "MAV_SYS_ID", "MAV_TYPE")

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
    """One onboard log, read: what it is and its samples (consumed once, in log order)."""

    path: str
    format: str  # "DataFlash" | "ULog"
    autopilot: str  # "ArduPilot" | "PX4"
    sysid: int
    mav_type: str | None  # MAV_TYPE name (FIXED_WING, QUADROTOR, ...), None when the log does not say
    vehicle: str  # the firmware's own words ("ArduPlane V4.5.7"), or ""
    start_s: float  # boot time of the log's first record: the report's t = 0
    samples: Iterable[Sample]
    params: dict[str, float] = field(default_factory=dict)
    #: signal -> "MESSAGE.Field" (or "topic.field") that fed it (``prepare`` fills it)
    fed: dict[str, str] = field(default_factory=dict)
    #: parameters the reader used where the profile leaves a value open: name -> what it set
    params_used: dict[str, str] = field(default_factory=dict)
    stats: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: the same samples as columns (``columns.Columns``: what ``prepare`` built), None before
    columns: Columns | None = None

    def summary(self) -> dict[str, Any]:
        """The report's ``onboard`` block."""
        logged = {k: v for k, v in sorted(self.params.items()) if k.startswith(REPORTED_PARAMS)}
        return {"format": self.format, "autopilot": self.autopilot, "vehicle": self.vehicle,
                "sysid": self.sysid, "mav_type": self.mav_type,
                "signals": dict(sorted(self.fed.items())), "params_used": dict(sorted(self.params_used.items())),
                "params_logged": logged, "read_stats": dict(self.stats)}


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

    def mask(self, source: str, t: np.ndarray) -> np.ndarray:
        """``keep`` over a source's sample times, as a boolean mask."""
        dt = self.dt.get(source)
        if dt is None or not t.size:
            return np.ones(t.size, dtype=bool)
        half = 0.5 * dt
        tl = t.tolist()
        out = bytearray(len(tl))
        due = self.due.get(source)
        start = 0
        if due is None:
            due, out[0], start = tl[0] + dt, 1, 1
        lim = due - half
        for i in range(start, len(tl)):  # (``keep``'s rule, inlined: this runs once per sample of the log)
            x = tl[i]
            if x >= lim:
                out[i] = 1
                d2, x2 = due + dt, x + half
                due = d2 if d2 > x2 else x2
                lim = due - half
        self.due[source] = due
        mask = np.frombuffer(bytes(out), dtype=np.uint8).astype(bool)
        self.dropped += int(mask.size - np.count_nonzero(mask))
        return mask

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


def system_id(param: float | None) -> int:
    """The MAVLink system id a log's parameter gives (1 when absent or not 1-255)."""
    return int(param) if param is not None and 1 <= param <= 255 else 1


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


def prepare(topics: dict[str, Topic], design_hz: dict[str, float], order: dict[str, list[str]],
            log: OnboardLog) -> Iterator[Sample]:
    """The samples of ``topics`` on whole arrays: out-of-order ones dropped (``columns.in_order``), each
    source thinned to its target rate (``Decimator``), a less preferred source of a signal (``order``)
    blanked while a better one has been heard within ``decode.FALLBACK_S`` (the MAVLink decoder's rule),
    the ISA density added beside each altitude; then merged in log order into ``log.columns``
    (``columns.build``: the rejections of the rows the thinning dropped still count). Returns them as
    ``(t, source, updates)`` samples; ``log.fed`` says which field fed which signal, ``log.stats`` what
    was thinned."""
    late = 0
    for name, tp in list(topics.items()):
        topics[name], n = in_order(tp)
        late += n
    rates = source_rates({k: tp.signals for k, tp in topics.items()}, design_hz)
    dec = Decimator(rates)
    keep = {name: dec.mask(name, tp.t) if _faster(tp.t, rates.get(name)) else np.ones(tp.t.size, dtype=bool)
            for name, tp in topics.items()}
    for sig, srcs in order.items():
        present = [k for k in srcs if k in topics and sig in topics[k].signals]
        for i, name in enumerate(present[1:], 1):
            tp = topics[name]
            heard = np.zeros(tp.t.size, dtype=bool)
            for better in present[:i]:
                b = topics[better]
                fed = keep[better] & ~np.isnan(b.values[:, b.signals.index(sig)])
                bt = b.t[fed]  # (increasing: in_order)
                k = np.searchsorted(bt, tp.t, side="right") - 1
                heard |= (k >= 0) & (tp.t - bt[np.clip(k, 0, None)] <= FALLBACK_S) if bt.size else False
            tp.values[heard, tp.signals.index(sig)] = np.nan
    dropped = {name: topics[name].rows(~k) for name, k in keep.items() if not k.all()}
    topics = {name: tp if keep[name].all() else tp.rows(keep[name]) for name, tp in topics.items()}
    counts: dict[tuple[str, str], int] = {}
    names: dict[tuple[str, str], str] = {}
    for name, tp in list(topics.items()):
        if "alt" in tp.signals and "rho" not in tp.signals:
            alt = tp.values[:, tp.signals.index("alt")]
            rho = np.full(alt.size, math.nan)
            has = np.flatnonzero(~np.isnan(alt))  # (a blanked fallback altitude has no density either)
            rho[has] = [isa_density(a) for a in alt[has].tolist()]
            topics[name] = tp = Topic(tp.t, [*tp.signals, "rho"], tp.fields, np.column_stack([tp.values, rho]),
                                      tp.order)
        for j, sig in enumerate(tp.signals):
            n = int(np.count_nonzero(~np.isnan(tp.values[:, j])))
            if n and sig != "rho":
                counts[(sig, name)] = n
                names[(name, sig)] = tp.fields.get(sig, name)
    log.fed.update(_fed(counts, names))
    log.stats["decimated"] = dec.dropped
    if late:
        log.stats["out_of_order"] = late
    log.columns = build(topics, dropped, late)
    return log.columns.samples()


def _faster(t: np.ndarray, hz: float | None) -> bool:
    """Whether any interval of ``t`` is shorter than ``1 / hz``: else ``Decimator`` keeps every sample
    (each is at or after its due time) and need not look at them one by one."""
    return hz is not None and hz > 0 and t.size > 1 and bool(np.diff(t).min() < 1.0 / hz)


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
