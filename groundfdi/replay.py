"""``groundfdi replay``: run a log through the router and pipelines as fast as possible.

The report is the DESIGN.md replay report; it adds ``read_stats`` (records,
corrupt bytes skipped, unknown messages, truncated tail), per-aircraft
``link`` counters and ``warnings``. Replaying the same log twice gives the
same events (only ``wall_s`` and ``realtime_factor`` differ).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import NoRecordsError
from .events import Event
from .profile import MonitorConfig, load_monitor_config
from .router import Router
from .telemetry.clock import REBOOT_BACK_S, boot_time
from .telemetry.onboard import OnboardLog, open_onboard, sniff
from .telemetry.tlog import ReadStats, read_source

#: a record-time gap longer than this is either silence or the record clock leaping
SILENT_TICKS_S = 10.0
#: records read ahead after such a gap to find a message with a boot clock
LOOKAHEAD = 64


#: a log with more than this share of its bytes unreadable gets a warning (the wrong file, or badly damaged)
UNREADABLE_WARN = 0.5


@dataclass
class ReplayResult:
    report: dict[str, Any]
    router: Router
    stats: ReadStats
    series: dict[int, dict[str, dict[str, Any]]] = field(default_factory=dict)

    @property
    def events(self) -> list[dict[str, Any]]:
        return [e for ac in self.report["aircraft"] for e in ac["events"]]


def replay(
    log_path: str | Path,
    airframe: str | None = None,
    config: MonitorConfig | str | Path | None = None,
    record_series: bool = False,
    sinks: Iterable[Callable[[Event], None]] = (),
    progress: Callable[[int], None] | None = None,
    messages: Iterable[tuple[float, Any]] | None = None,
    overrides: dict[str, Any] | None = None,
) -> ReplayResult:
    """Replay ``log_path``: a .tlog, an onboard log (DataFlash .bin, ULog .ulg: chosen by content,
    ``telemetry.onboard``) or any pymavlink connection string; ``overrides`` (dotted profile keys ->
    values, e.g. ``{"pipelines.airspeed.level_k": 1.4}``) are set on every profile."""
    cfg = config if isinstance(config, MonitorConfig) else load_monitor_config(config)
    router = Router(cfg, airframe=airframe, record_series=record_series, overrides=overrides)
    if airframe is not None:
        router._profile(airframe)  # a broken --airframe is an error even if no aircraft is heard
    sinks = list(sinks)
    kind = sniff(log_path) if messages is None else None
    if kind is not None:
        return _replay_onboard(log_path, kind, router, record_series, sinks, progress)
    stats = ReadStats()
    source = messages if messages is not None else read_source(log_path, stats)
    first: float | None = None
    last = 0.0
    n = 0
    wall0 = time.perf_counter()
    route = router.route
    tick_at = 0.0
    it = iter(source)
    ahead: deque[tuple[float, Any]] = deque()  # records read ahead to judge a gap
    while True:
        if ahead:
            recv_t, msg = ahead.popleft()
        else:
            rec = next(it, None)
            if rec is None:
                break
            recv_t, msg = rec
        if first is None:
            first = tick_at = recv_t
        if recv_t >= tick_at:
            if recv_t - last > SILENT_TICKS_S and _record_clock_leapt(router, msg, recv_t - last, it, ahead):
                tick_at = recv_t + 1.0  # the aircraft did not fall silent: the record clock leapt
            else:
                tick_at = _tick_silent(router, tick_at, recv_t, last, first, sinks)
        last = recv_t
        n += 1
        events = route(msg, recv_t, recv_t - first)
        if events and sinks:
            _to_sinks(events, sinks)
        if progress is not None and not n & 0x3FFF:
            progress(n)
    wall = time.perf_counter() - wall0
    if n == 0 and messages is None:
        what = "in" if Path(str(log_path)).is_file() else "from"
        raise NoRecordsError(f"no MAVLink records {what} {log_path}")
    duration = (last - first) if first is not None else 0.0
    report = _report(log_path, first if first is not None else 0.0, duration, n, wall, router,
                     stats.as_dict(), _unreadable_warning(log_path, stats))
    return _finish(report, router, record_series, stats)


def _report(log_path: str | Path, first: float, duration: float, n: int, wall: float, router: Router,
            read_stats: dict[str, Any], warnings: list[str]) -> dict[str, Any]:
    return {
        "log": str(log_path),
        "first_record_unix": first,
        "duration_s": round(duration, 3),
        "messages": n,
        "wall_s": round(wall, 4),
        "realtime_factor": round(duration / wall, 1) if wall > 0 else 0.0,
        "aircraft": [],
        "read_stats": read_stats,
        "ignored": dict(router.ignored),
        # heard but not diagnosed (not in the config's [aircraft], or not an aircraft type)
        "not_diagnosed": [{"sysid": k, "mav_type": v} for k, v in sorted(router.not_diagnosed.items())],
        "warnings": list(router.warnings) + warnings,
    }


def _finish(report: dict[str, Any], router: Router, record_series: bool, stats: ReadStats) -> ReplayResult:
    """Per-aircraft blocks of the report (and the recorded series)."""
    series: dict[int, dict[str, dict[str, Any]]] = {}
    for sysid in sorted(router.aircraft):
        ac = router.aircraft[sysid]
        link = ac.link
        report["aircraft"].append({
            "sysid": sysid,
            "airframe": ac.profile.name,
            "profile": ac.profile.path,
            "pipelines": list(ac.profile.run),
            "diagnosis_off": ac.diagnosis_off(),
            "events": [e.to_dict() for e in ac.events],
            "link": {
                "messages": link.messages,
                "duplicates": link.duplicates,
                "out_of_order": link.out_of_order,
                "reboots": link.reboots,
                "pipeline_errors": link.pipeline_errors,
                "rejected_values": dict(ac.sig.rejected),
                "clock": dataclasses.asdict(ac.decoder.clock.counters),
                "rates_hz": {k: round(v, 2) for k, v in link.rates().items()},
            },
        })
        if record_series:
            series[sysid] = ac.series_arrays()
    return ReplayResult(report, router, stats, series)


def _replay_onboard(log_path: str | Path, kind: str, router: Router, record_series: bool,
                    sinks: list[Callable[[Event], None]], progress: Callable[[int], None] | None) -> ReplayResult:
    """Replay an onboard log (``telemetry.onboard``): its one aircraft gets SI samples on the boot
    clock (``Aircraft.handle_columns``); t = 0 is the log's first record."""
    def configure(log: OnboardLog) -> tuple[Any, dict[str, float]] | None:
        why = f"is of a {log.format} log that does not say its vehicle type"
        ac = router.aircraft_for(log.sysid, log.mav_type, why)
        return None if ac is None else (ac.profile.telemetry, ac.design_rates())

    log = open_onboard(log_path, kind, configure)
    ac = router.aircraft.get(log.sysid)
    n = 0
    t0 = log.start_s
    last = t0
    wall0 = time.perf_counter()
    if ac is not None and log.columns is not None:
        cols = log.columns
        log.stats["consumed"] = ac.handle_columns(cols, t0, (lambda evs: _to_sinks(evs, sinks)) if sinks else None,
                                                  progress)
        n = len(cols)
        if n:
            last = float(cols.t[-1])
        if progress is not None:
            progress(n)
        if n == 0:
            raise NoRecordsError(f"no samples groundfdi reads in {log_path} ({log.format} log without "
                                 "any of the messages of docs/telemetry.md's table)")
    wall = time.perf_counter() - wall0
    report = _report(log_path, t0, max(0.0, last - t0), n, wall, router, dict(log.stats), log.warnings)
    report["onboard"] = log.summary()
    return _finish(report, router, record_series, ReadStats(records=n, extra=dict(log.stats)))


def _tick_silent(router: Router, tick_at: float, recv_t: float, last: float, first: float,
                 sinks: list[Callable[[Event], None]]) -> float:
    """Silence is time too: as the live monitor's housekeeping does, step the periodic
    pipelines (health: "signal missing") of aircraft not heard for a second, once per
    second of record time up to ``recv_t``. In a silence longer than ``SILENT_TICKS_S`` only
    its first ``SILENT_TICKS_S`` seconds and its last second are ticked: nothing changes for a
    silent aircraft in between, so the work is constant whatever the gap. Returns the next
    tick time."""
    while tick_at <= recv_t:
        for ac in router.aircraft.values():
            if tick_at - ac.link.last_heard >= 1.0:
                for ev in ac.tick(tick_at, tick_at - first):
                    for s in sinks:
                        s(ev)
        tick_at += 1.0
        if last + SILENT_TICKS_S < tick_at < recv_t - 1.0:
            tick_at = recv_t - 1.0 + (tick_at - recv_t) % 1.0
    return tick_at


def _record_clock_leapt(router: Router, msg: Any, gap: float, it: Iterator[tuple[float, Any]],
                        ahead: deque[tuple[float, Any]]) -> bool:
    """Whether a gap of ``gap`` s of record time before ``msg`` is the record clock leaping
    rather than silence: the first boot-clock message after it (read ahead, at most
    ``LOOKAHEAD`` records) shows its aircraft's boot clock advanced far less than the record
    clock."""
    i = 0
    while True:
        ac = router.aircraft.get(msg.get_srcSystem())
        bt = boot_time(msg)
        if ac is not None and bt is not None and ac.decoder.clock.started:
            advance = bt - ac.decoder.clock.last_boot
            return -REBOOT_BACK_S <= advance < gap - SILENT_TICKS_S
        if i == len(ahead):
            if i >= LOOKAHEAD:
                return False
            rec = next(it, None)
            if rec is None:
                return False
            ahead.append(rec)
        msg = ahead[i][1]
        i += 1


def _unreadable_warning(log_path: str | Path, stats: ReadStats) -> list[str]:
    p = Path(str(log_path))
    size = p.stat().st_size if p.is_file() else 0
    if size and stats.skipped_bytes > UNREADABLE_WARN * size:
        return [f"{p}: {100 * stats.skipped_bytes / size:.0f}% of the file is not readable MAVLink records "
                "(the wrong file, or badly damaged)"]
    return []


def _to_sinks(events: list[Event], sinks: list[Callable[[Event], None]]) -> None:
    for ev in events:
        for s in sinks:
            s(ev)


def write_report(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=1) + "\n")
