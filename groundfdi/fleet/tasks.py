"""What one fleet task computes: the rows of one log, from the function ``groundfdi check`` runs.

A row is one (log, aircraft): its profile, the log's span, the aircraft's link counters, every
alarm raised and cleared with its time, the truth comparison and the pipelines off for their
input rates. A log that cannot be replayed is one row with ``sysid`` -1 and its ``error``.
Nested values (alarms, rates, off reasons) are JSON text, so the table is flat and exact.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..check import LogResult, check_replay

#: the columns of a fleet row, in order (``store`` writes them with these types)
COLUMNS: dict[str, str] = {
    "log": "string", "variant": "string", "sysid": "int64", "airframe": "string", "profile": "string",
    "duration_s": "float64", "messages": "int64", "duplicates": "int64", "out_of_order": "int64",
    "reboots": "int64", "pipeline_errors": "int64", "rates_hz": "string", "rejected_values": "string",
    "diagnosis_off": "string", "alarms": "string", "n_alarms": "int64", "truth_faults": "int64",
    "detected": "int64", "missed": "int64", "delays_s": "string", "false_alarms": "int64",
    "false_alarm_events": "string", "wrong_counts": "string", "has_truth": "bool",
    "log_passed": "bool", "error": "string",
    "wall_s": "float64",
}
#: the one column that depends on the machine, not the log (left out of "identical")
TIMING_COLUMNS = ("wall_s",)
#: the event fields a row keeps of each alarm
ALARM_FIELDS = ("t", "state", "fault", "pipeline", "severity", "sensor")


def _json(x: Any) -> str:
    return json.dumps(x, sort_keys=True, separators=(",", ":"))


def log_rows(res: LogResult, report: dict[str, Any] | None, variant: str = "") -> list[dict[str, Any]]:
    """The rows of one checked log (``check_replay``'s result)."""
    base = {"log": res.log, "variant": variant, "log_passed": res.passed, "error": res.error, "wall_s": res.wall_s,
            "wrong_counts": _json(res.wrong_counts), "has_truth": res.judged}
    aircraft = report["aircraft"] if report else []
    sysids = sorted({a["sysid"] for a in aircraft} | {int(f.truth.get("sysid", 1)) for f in res.faults}
                    | {int(e["sysid"]) for e in res.false_alarms})
    if report is None:
        sysids = [-1]
    by_id = {a["sysid"]: a for a in aircraft}
    rows = []
    for sysid in sysids:
        ac = by_id.get(sysid, {})
        link = ac.get("link", {})
        faults = [f for f in res.faults if int(f.truth.get("sysid", 1)) == sysid]
        false = [e for e in res.false_alarms if e["sysid"] == sysid]
        alarms = [{k: e[k] for k in ALARM_FIELDS} for e in ac.get("events", [])
                  if e["severity"] != "info" or e["state"] == "raised"]
        rows.append({
            **base, "sysid": sysid, "airframe": ac.get("airframe", ""), "profile": ac.get("profile", ""),
            "duration_s": float(report["duration_s"]) if report else 0.0,
            "messages": int(link.get("messages", 0)), "duplicates": int(link.get("duplicates", 0)),
            "out_of_order": int(link.get("out_of_order", 0)), "reboots": int(link.get("reboots", 0)),
            "pipeline_errors": int(link.get("pipeline_errors", 0)),
            "rates_hz": _json(link.get("rates_hz", {})), "rejected_values": _json(link.get("rejected_values", {})),
            "diagnosis_off": _json(ac.get("diagnosis_off", {})), "alarms": _json(alarms),
            "n_alarms": sum(1 for e in alarms if e["state"] == "raised" and e["severity"] != "info"),
            "truth_faults": len(faults), "detected": sum(f.detected for f in faults),
            "missed": sum(not f.detected for f in faults),
            "delays_s": _json([f.delay_s for f in faults if f.delay_s is not None]),
            "false_alarms": len(false),
            "false_alarm_events": _json([{k: e[k] for k in ("t", "fault", "pipeline")} for e in false]),
        })
    return rows


def check_task(log: str, airframe: str | None = None, config: str | None = None,
               overrides: dict[str, Any] | None = None, variant: str = "") -> list[dict[str, Any]]:
    """One fleet task: ``check_replay`` on ``log`` and its rows."""
    res, report = check_replay(Path(log), airframe=airframe, config=config, overrides=overrides,
                               require_truth=False)
    return log_rows(res, report, variant)


def error_rows(log: str, message: str, variant: str = "") -> list[dict[str, Any]]:
    """The row of a log whose task itself failed (an exception out of it, a worker it kept killing)."""
    return log_rows(LogResult(log, error=message, judged=False), None, variant)
