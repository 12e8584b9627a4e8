"""``groundfdi check``: replay logs that have a ``NAME.truth.json`` and compare.

Rules (also in docs/check.md):

- A truth fault is **detected** when the same aircraft raises an alarm with
  the same fault name (isolation is the fault name: ``airspeed_sensor`` vs
  ``gps`` vs ``propulsion``, ``left_`` vs ``right_elevon_stuck``) at a time
  in ``[t_start, t_start + detect_within_s]``; an alarm already standing at
  ``t_start`` counts too. ``detect_within_s`` comes from the truth file,
  else ``DEFAULT_DETECT_S``.
- A **false alarm** is any raised critical or warning event whose fault is a
  diagnosis fault (DESIGN.md's fault names) and that lies outside every truth
  window of its aircraft with the same fault name, a window being
  ``[t_start, t_end + CLEAR_GRACE_S]`` (``t_end`` null = to the end). Info
  events (inputs stale, reboots) never count. An unisolated warning
  (``events.UNISOLATED``: ``airspeed_inconsistent``, "pitot or propulsion, not
  yet isolated"; ``elevon_stuck``, "an elevon is stuck, side not yet known") is
  judged against the windows of the faults it stands for: inside one it is
  neither a detection nor a false alarm, outside every one a false alarm.
- A truth file may also give ``events``: fault name -> how many raised events of it the
  replay must have (e.g. ``{"vehicle_reboot": 1}``, ``{"diagnosis_off": 1}``: the quirks of a
  field-like log, ``sim.autopilot_style``); any other count is a failure.
- A log passes when every truth fault is detected, there is no false alarm and every
  expected event count matches. Exit status 1 if any log fails.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import NoRecordsError, SourceError
from .events import FAULTS, UNISOLATED
from .replay import replay
from .sim import LOG_SUFFIXES, truth_path

DEFAULT_DETECT_S = 60.0
CLEAR_GRACE_S = 30.0
#: unsided warnings and the truth faults whose windows they may stand in


@dataclass
class FaultResult:
    truth: dict[str, Any]
    detected: bool
    delay_s: float | None
    by: str = ""

    @property
    def name(self) -> str:
        f = self.truth
        return f"sys{f.get('sysid', 1)} {f['fault']} {f.get('kind', '')} @{f['t_start']:.1f}s"


@dataclass
class LogResult:
    log: str
    faults: list[FaultResult] = field(default_factory=list)
    false_alarms: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0
    error: str = ""
    wrong_counts: list[str] = field(default_factory=list)  # "vehicle_reboot: 2, expected 1"
    judged: bool = True  # False: no truth file (only ``fleet check`` replays such a log)

    @property
    def passed(self) -> bool:
        return (not self.error and all(f.detected for f in self.faults) and not self.false_alarms
                and not self.wrong_counts)


def load_truth(path: str | Path) -> list[dict[str, Any]]:
    data = json.loads(Path(path).read_text())
    faults = data.get("faults", [])
    if not isinstance(faults, list):
        raise ValueError(f"{path}: 'faults' must be a list")
    for i, f in enumerate(faults):
        for k in ("fault", "t_start"):
            if k not in f:
                raise ValueError(f"{path}: faults[{i}] lacks {k!r}")
    return faults


def compare(events: list[dict[str, Any]], truth: list[dict[str, Any]]) -> tuple[list[FaultResult], list[dict]]:
    raised = [e for e in events if e["state"] == "raised"]
    results = []
    for f in truth:
        sysid = f.get("sysid", 1)
        t0 = float(f["t_start"])
        within = f.get("detect_within_s") or DEFAULT_DETECT_S
        best: dict[str, Any] | None = None
        for e in raised:
            if e["sysid"] != sysid or e["fault"] != f["fault"]:
                continue
            if t0 <= e["t"] <= t0 + within or (e["t"] < t0 and _standing_at(e, events, t0)):
                if best is None or e["t"] < best["t"]:
                    best = e
        results.append(FaultResult(
            f, best is not None, None if best is None else max(0.0, best["t"] - t0),
            "" if best is None else best["pipeline"]))
    false_alarms = []
    for e in raised:
        if e["severity"] not in ("critical", "warning") or not (e["fault"] in FAULTS or e["fault"] in UNISOLATED):
            continue
        names = UNISOLATED.get(e["fault"], (e["fault"],))
        inside = False
        for f in truth:
            if f.get("sysid", 1) != e["sysid"] or f["fault"] not in names:
                continue
            end = f.get("t_end")
            end = math.inf if end is None else float(end) + CLEAR_GRACE_S
            if float(f["t_start"]) <= e["t"] <= end:
                inside = True
                break
        if not inside:
            false_alarms.append(e)
    return results, false_alarms


def _standing_at(ev: dict[str, Any], events: list[dict[str, Any]], t: float) -> bool:
    """Whether alarm ``ev`` (raised before ``t``) is still raised at ``t``."""
    for e in events:
        if (e["state"] == "cleared" and e["sysid"] == ev["sysid"] and e["pipeline"] == ev["pipeline"]
                and e["fault"] == ev["fault"] and ev["t"] <= e["t"] <= t):
            return False
    return True


def check_log(log: Path, airframe: str | None = None, config: str | Path | None = None,
              overrides: dict[str, Any] | None = None) -> LogResult:
    return check_replay(log, airframe, config, overrides)[0]


def check_replay(log: Path, airframe: str | None = None, config: str | Path | None = None,
                 overrides: dict[str, Any] | None = None,
                 require_truth: bool = True) -> tuple[LogResult, dict[str, Any] | None]:
    """``check_log`` with the replay report (None when the log could not be replayed);
    ``overrides`` (dotted profile keys -> values) go to ``replay``. Without ``require_truth`` a
    log with no truth file is replayed and judged on nothing (``LogResult.judged`` false)."""
    res = LogResult(str(log))
    try:
        judged = require_truth or truth_path(log).is_file()
        truth = load_truth(truth_path(log)) if judged else []
        rr = replay(log, airframe=airframe, config=config, overrides=overrides)
    except (NoRecordsError, SourceError) as e:  # their message names the log
        res.error = str(e)
        return res, None
    except Exception as e:  # a broken log or truth file is a failed check, not a crash
        res.error = f"{type(e).__name__}: {e}"
        return res, None
    res.wall_s = rr.report["wall_s"]
    res.judged = judged
    if judged:
        res.faults, res.false_alarms = compare(rr.events, truth)
        res.wrong_counts = event_counts(rr.events, load_expected_events(truth_path(log)))
    return res, rr.report


def load_expected_events(path: str | Path) -> dict[str, int]:
    """The truth file's ``events`` (fault name -> count of raised events), empty if none."""
    exp = json.loads(Path(path).read_text()).get("events", {})
    if not isinstance(exp, dict) or not all(isinstance(v, int) for v in exp.values()):
        raise ValueError(f"{path}: 'events' must map fault names to counts")
    return exp


def event_counts(events: list[dict[str, Any]], expected: dict[str, int]) -> list[str]:
    """The expected counts of raised events that the replay does not have."""
    out = []
    for fault, n in sorted(expected.items()):
        got = sum(1 for e in events if e["fault"] == fault and e["state"] == "raised")
        if got != n:
            out.append(f"{fault}: {got}, expected {n}")
    return out


def find_logs(target: str | Path) -> list[Path]:
    p = Path(target)
    if p.is_dir():
        return sorted(x for x in p.iterdir() if x.suffix.lower() in LOG_SUFFIXES and truth_path(x).is_file())
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such log or directory")
    if not truth_path(p).is_file():
        raise FileNotFoundError(f"{p}: no truth file {truth_path(p).name} beside it")
    return [p]


def junit_xml(results: list[LogResult]) -> str:
    """JUnit XML: per log one test case per truth fault and one for false alarms. ``time`` is run
    time (a log's replay time on its first case, the suite's total on the suite); a detection
    delay is a ``detection_delay_s`` property of its case."""
    suite = ET.Element("testsuite", name="groundfdi-check")
    n = fails = 0
    for r in results:
        stem = Path(r.log).name
        start = len(suite)

        def case(name: str, stem: str = stem) -> ET.Element:
            return ET.SubElement(suite, "testcase", classname=stem, name=name, time="0.000")

        if r.error:
            n += 1
            fails += 1
            ET.SubElement(case("replay"), "failure", message=r.error)
            suite[start].set("time", f"{r.wall_s:.3f}")
            continue
        for f in r.faults:
            n += 1
            tc = case(f"detect {f.name}")
            if f.delay_s is not None:
                props = ET.SubElement(tc, "properties")
                ET.SubElement(props, "property", name="detection_delay_s", value=f"{f.delay_s:.2f}")
            if not f.detected:
                fails += 1
                ET.SubElement(tc, "failure", message="not detected within the allowed delay")
        if r.wrong_counts:
            n += 1
            fails += 1
            tc = ET.SubElement(suite, "testcase", classname=stem, name="event counts")
            ET.SubElement(tc, "failure", message="; ".join(r.wrong_counts))
        n += 1
        tc = case("no false alarms")
        if r.false_alarms:
            fails += 1
            msg = "; ".join(f"{e['fault']} at t={e['t']:.1f}s ({e['pipeline']})" for e in r.false_alarms[:5])
            ET.SubElement(tc, "failure", message=f"{len(r.false_alarms)} false alarm(s): {msg}")
        suite[start].set("time", f"{r.wall_s:.3f}")
    suite.set("tests", str(n))
    suite.set("failures", str(fails))
    suite.set("time", f"{sum(r.wall_s for r in results):.3f}")
    return ET.tostring(suite, encoding="unicode")


def results_table(results: list[LogResult]) -> Any:
    from rich.table import Table

    t = Table(title="groundfdi check")
    for col in ("log", "truth fault", "detected", "delay s", "by", "false alarms", "result"):
        t.add_column(col)
    for r in results:
        name = Path(r.log).name
        verdict = "[green]PASS[/]" if r.passed else "[bold red]FAIL[/]"
        if r.error:
            t.add_row(name, r.error[:60], "", "", "", "", verdict)
            continue
        fa = str(len(r.false_alarms)) if not r.false_alarms else (
            f"[red]{len(r.false_alarms)}: " + ", ".join(f"{e['fault']}@{e['t']:.0f}s" for e in r.false_alarms[:3])
            + "[/]")
        if r.wrong_counts:
            fa += " [red]" + "; ".join(r.wrong_counts) + "[/]"
        if not r.faults:
            t.add_row(name, "(fault-free)", "", "", "", fa, verdict)
        for i, f in enumerate(r.faults):
            t.add_row(name if i == 0 else "", f.name, "yes" if f.detected else "[red]NO[/]",
                      "" if f.delay_s is None else f"{f.delay_s:.1f}", f.by, fa if i == 0 else "",
                      verdict if i == 0 else "")
    return t
