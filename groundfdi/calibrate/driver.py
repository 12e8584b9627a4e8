"""The offline drivers of calibration, tests and benchmarks: a pipeline's series over a flight.

``record_log`` runs a log through the same path as ``groundfdi replay`` (Router, Aircraft) and
returns what the pipelines recorded and the raw signals they accepted. ``run_stream`` steps one
pipeline with a ``SignalStream`` (every signal update of one aircraft in time order, e.g. a
simulator's signals without MAVLink) and records its series at every step.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..pipeline import Pipeline
from ..profile import Profile
from ..signals import SignalState

SignalStream = tuple[np.ndarray, list[str], np.ndarray, np.ndarray]  # (t, names, name index, value)


def signal_stream(signals: dict[str, tuple[np.ndarray, np.ndarray]]) -> SignalStream:
    """Merge per-signal (t, value) arrays into one time-ordered update stream."""
    names = sorted(signals)
    ts = [np.asarray(signals[k][0], dtype=float) for k in names]
    idx = np.concatenate([np.full(a.size, i) for i, a in enumerate(ts)])
    t = np.concatenate(ts)
    v = np.concatenate([np.asarray(signals[k][1], dtype=float) for k in names])
    order = np.lexsort((idx, t))
    return t[order], names, idx[order], v[order]


@dataclass
class Recording:
    """One aircraft's part of a log as the pipelines saw it."""

    sysid: int
    #: each pipeline's series at every step (``"t"`` plus the pipeline's series names)
    series: dict[str, dict[str, np.ndarray]]
    #: the accepted updates of the requested raw signals, one stream per boot (a reboot or the
    #: move to the boot clock starts a new one)
    signals: list[SignalStream]


def record_log(path: str | Path, profile: Profile, signals: Iterable[str] = (),
               sysid: int | None = None) -> Recording:
    """Replay ``path`` as ``groundfdi replay`` does (Router and Aircraft: de-duplication,
    out-of-order drop, reboots, range rejection, component filter) with ``profile`` (in memory:
    a calibration's parameters need no file) for the first aircraft heard, or ``sysid``. An
    onboard log (.bin, .ulg: ``telemetry.onboard``) goes through ``Aircraft.handle_columns``."""
    from ..router import Router
    from ..telemetry.onboard import sniff
    from ..telemetry.tlog import read_source

    router = Router(airframe=profile.name, record_series=True)
    router._profiles[profile.name] = profile  # the profile object itself, not a file of that name
    wanted = tuple(signals)
    segments: list[dict[str, tuple[list[float], list[float]]]] = [{}]
    seen: dict[str, float] = {}

    def collect(ac: Any) -> None:
        time, value = ac.sig.time, ac.sig.value
        if any(n in seen and n not in time for n in wanted):  # signals cleared: a new boot
            segments.append({})
            seen.clear()
        for n in wanted:
            tn = time.get(n)
            if tn is not None and seen.get(n) != tn:
                seen[n] = tn
                lst = segments[-1].setdefault(n, ([], []))
                lst[0].append(tn)
                lst[1].append(value[n])

    kind = sniff(path)
    ac = None
    if kind is not None:
        ac, updates = _record_onboard(path, kind, router, sysid, wanted)
        segments = [{k: (t.tolist(), v.tolist()) for k, (t, v) in updates.items()}]
    else:
        first: float | None = None
        for recv_t, msg in read_source(path):
            if first is None:
                first = recv_t
            router.route(msg, recv_t, recv_t - first)
            if ac is None:
                if not router.aircraft or (sysid is not None and sysid not in router.aircraft):
                    continue
                ac = router.aircraft[sysid if sysid is not None else next(iter(router.aircraft))]
            if wanted:
                collect(ac)
    if ac is None:
        raise ValueError(f"{path}: no aircraft heard")
    streams = [signal_stream({k: (np.asarray(a), np.asarray(b)) for k, (a, b) in seg.items()})
               for seg in segments if seg]
    return Recording(ac.sysid, ac.series_arrays(), streams)


def _record_onboard(path: str | Path, kind: str, router: Any, sysid: int | None,
                    wanted: tuple[str, ...]) -> tuple[Any, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """The aircraft of an onboard log, its columns replayed (``Aircraft.handle_columns``: the same
    series as sample by sample), and the updates of the ``wanted`` signals (``Columns.updates``)."""
    from ..telemetry.onboard import open_onboard

    box: list[Any] = []

    def configure(log: Any) -> Any:
        ac = router.aircraft_for(log.sysid if sysid is None else sysid, log.mav_type, "is of an onboard log")
        if ac is not None:
            box.append(ac)
        return None if ac is None else (ac.profile.telemetry, ac.design_rates())

    log = open_onboard(path, kind, configure)
    if not box or log.columns is None:
        return None, {}
    ac = box[0]
    ac.handle_columns(log.columns, log.start_s)
    return ac, log.columns.updates(wanted)


def run_stream(pipe: Pipeline, stream: SignalStream, record: Iterable[str] | None = None,
               on_verdicts: Any = None) -> dict[str, np.ndarray]:
    """Drive ``pipe`` with a stream; returns the recorded series (``"t"`` plus ``record`` names,
    default all) at every step. ``on_verdicts(t, verdicts)`` sees each step's verdicts."""
    t_arr, names, idx, val = stream
    trig = {names.index(x) for x in pipe.triggers if x in names}
    keys = list(pipe.series) if record is None else list(record)
    rec: dict[str, list[float]] = {k: [] for k in ["t", "stale", *keys]}
    sig = SignalState()
    value, time = sig.value, sig.time
    series = pipe.series
    for t, i, v in zip(t_arr.tolist(), idx.tolist(), val.tolist(), strict=True):
        name = names[i]
        value[name] = v
        time[name] = t
        if i in trig:
            verdicts = pipe.step(t, sig)
            if on_verdicts is not None:
                on_verdicts(t, verdicts)
            rec["t"].append(t)
            rec["stale"].append(1.0 if pipe.stale else 0.0)
            for k in keys:
                rec[k].append(series.get(k, math.nan))
    return {k: np.asarray(v) for k, v in rec.items()}
