"""Calibration of pipelines on fault-free logs (``groundfdi calibrate --pipeline NAME``).

One module per pipeline, each registering its ``calibrate(logs, profile_path, out_path,
pfa_per_hour, mapper=serial_map) -> report`` with ``@register(name)``: it fits the pipeline's
thresholds and writes them into a copy of the profile. Calibration reads logs as replay does and
drives the pipelines through ``driver.py``; the pipelines themselves know nothing of logs or
profile files.

Each calibration is a map-reduce over a ``pooled.Corpus``: a per-log function (replay one log,
reduce it to the per-sample statistics the fits read) whose results are kept where they were
computed, then pooled fits that ask them for fixed-size summaries (moments, extremes, counts,
the few samples that pin down an exact quantile: ``pooled.py``). ``groundfdi calibrate`` keeps
them in this process (``serial_map``), ``groundfdi fleet calibrate`` on the Dask workers: the
same functions either way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

from .pooled import Corpus, InProcess

#: ``mapper(fn, [args, ...])`` -> ``[fn(*args), ...]`` in the order of the arguments, and a corpus
#: that keeps per-log results where they were computed (``pooled.Corpus``)
Mapper = Corpus
Calibrator = Callable[..., str]  # (logs, profile_path, out_path, pfa_per_hour, mapper=serial_map) -> report

#: the mapper of ``groundfdi calibrate``: one log after another, in this process
serial_map = InProcess()

REGISTRY: dict[str, Calibrator] = {}


def register(name: str) -> Callable[[Calibrator], Calibrator]:
    def deco(fn: Calibrator) -> Calibrator:
        REGISTRY[name] = fn
        return fn

    return deco


def calibrator(name: str) -> Calibrator:
    """The calibration of pipeline ``name`` (KeyError naming the known ones)."""
    import importlib
    import pkgutil

    for mod in pkgutil.iter_modules(__path__):
        if mod.name not in ("driver", "pooled"):
            importlib.import_module(f"{__name__}.{mod.name}")
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"pipeline {name!r} has no calibration; calibrated: {', '.join(sorted(REGISTRY))}") from None


def calibration_job(pipeline: str, profile: str, out: str | None, command: str) -> tuple[Calibrator, Path, Path]:
    """(the calibration, the profile it starts from, the profile it writes: ``out`` or
    NAME.calibrated.toml beside the source) for ``groundfdi calibrate`` and ``fleet calibrate``;
    an unknown pipeline exits with one line naming ``command``."""
    from ..profile import find_config

    try:
        fn = calibrator(pipeline)
    except KeyError as e:
        raise SystemExit(f"{command}: {e.args[0]}") from None
    src = find_config(profile)
    return fn, src, Path(out) if out else src.with_name(src.stem + ".calibrated.toml")


#: below this many hours of fault-free logs calibrate warns: the fitted tails then rest on a few
#: minutes of each residual (the reference calibrations of docs/airspeed.md use tens of hours)
MIN_HOURS = 1.0
#: zero false alarms in H hours bound the rate below -ln(0.05) / H ~= 3 / H per hour at 95 %
#: confidence (Poisson, the "rule of three")
RULE_OF_THREE = -math.log(0.05)


def log_hours(log: Path) -> float:
    """Hours of record time in ``log``; a log whose truth file lists a fault is refused
    (ValueError naming it): calibration fits what fault-free looks like."""
    from ..check import load_truth
    from ..errors import NoRecordsError
    from ..sim import truth_path

    truth = truth_path(log)
    if truth.is_file():
        faults = load_truth(truth)
        if faults:
            names = ", ".join(sorted({str(f["fault"]) for f in faults}))
            raise ValueError(f"{log}: its truth file {truth.name} lists {len(faults)} fault(s) ({names}); "
                             "calibrate takes fault-free logs only")
    first = last = None
    for t in _times(log):
        first = t if first is None else first
        last = t
    if first is None or last is None:
        raise NoRecordsError(f"no MAVLink records in {log}")
    return (last - first) / 3600.0


def check_logs(logs: list[Path], pfa_per_hour: float, mapper: Mapper = serial_map) -> tuple[float, list[str]]:
    """(hours of log, lines to print) for calibration input (``log_hours`` of each log)."""
    hours = 0.0
    for h in mapper(log_hours, [(log,) for log in logs]):
        hours += h
    lines = [f"calibrating on {len(logs)} log(s), {hours:.2f} h: with no false alarm in them the rate is shown "
             f"below {RULE_OF_THREE / hours if hours > 0 else math.inf:.3g} per hour (95 %); the target "
             f"{pfa_per_hour:g} per hour rests on the fitted tails beyond that"]
    if hours < MIN_HOURS:
        lines.append(f"warning: {hours:.2f} h of logs is below the {MIN_HOURS:g} h minimum: the thresholds are "
                     "only as good as the hours behind them; add fault-free flights")
    return hours, lines


def _times(log: Path) -> Iterator[float]:
    """Record times of a tlog, or sample times of an onboard log (.bin, .ulg)."""
    from ..telemetry.mapping import TelemetryMap
    from ..telemetry.onboard import open_onboard, sniff
    from ..telemetry.tlog import ReadStats, read_tlog

    kind = sniff(log)
    if kind is None:
        for t, _m in read_tlog(log, ReadStats()):
            yield t
        return
    cols = open_onboard(log, kind, lambda _log: (TelemetryMap(), {})).columns
    if cols is not None:
        yield from cols.t.tolist()
