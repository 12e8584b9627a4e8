"""The tables ``fleet check`` prints: the fleet's totals, one line per aircraft, the failed logs."""

from __future__ import annotations

import json
import statistics
from collections import Counter, defaultdict
from typing import Any

from rich.table import Table

#: failed logs listed under the tables (the output has them all)
MAX_FAILED_LISTED = 20


def log_verdicts(rows: list[dict[str, Any]]) -> dict[str, bool]:
    """log -> passed (a log passes as ``groundfdi check`` says; a log without truth is not judged)."""
    return {r["log"]: r["log_passed"] for r in rows}


def failed_logs(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per failed log (its first), in log order."""
    seen: dict[str, dict[str, Any]] = {}
    for r in rows:
        if not r["log_passed"] and r["log"] not in seen:
            seen[r["log"]] = r
    return list(seen.values())


def _hours(rows: list[dict[str, Any]]) -> float:
    return sum({r["log"]: r["duration_s"] for r in rows}.values()) / 3600.0


def totals_table(rows: list[dict[str, Any]], wall_s: float) -> Table:
    logs = {r["log"] for r in rows}
    judged = {r["log"] for r in rows if r["has_truth"]}
    errors = {r["log"] for r in rows if r["error"]}
    failed = {r["log"] for r in failed_logs(rows)}
    delays = [d for r in rows for d in json.loads(r["delays_s"])]
    hours = _hours(rows)
    t = Table(title="groundfdi fleet check", show_header=False)
    t.add_column("")
    t.add_column("", justify="right")
    t.add_row("logs", f"{len(logs)} ({len(judged)} with truth, {len(errors)} unreadable)")
    t.add_row("aircraft flights", str(sum(1 for r in rows if r["sysid"] >= 0)))
    t.add_row("flight hours", f"{hours:.2f} ({hours * 3600 / wall_s:.0f}x real time)" if wall_s > 0 else f"{hours:.2f}")
    colour = "red" if failed else "green"
    t.add_row("passed / failed", f"{len(judged) - len(failed & judged)} / [{colour}]{len(failed)}[/]")
    t.add_row("truth faults detected / missed",
              f"{sum(r['detected'] for r in rows)} / {sum(r['missed'] for r in rows)}")
    t.add_row("detection delay s (median, max)",
              f"{statistics.median(delays):.1f}, {max(delays):.1f}" if delays else "")
    t.add_row("false alarms", str(sum(r["false_alarms"] for r in rows)))
    return t


def aircraft_table(rows: list[dict[str, Any]]) -> Table:
    """Per (airframe, sysid): flights, hours, the alarms raised by fault name, misses, false alarms."""
    groups: dict[tuple[str, int], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r["sysid"] >= 0:
            groups[(r["airframe"], r["sysid"])].append(r)
    t = Table(title="per aircraft")
    for col in ("airframe", "sysid", "flights", "hours", "alarms raised", "missed", "false alarms", "off"):
        t.add_column(col)
    for (airframe, sysid), rs in sorted(groups.items()):
        faults: Counter[str] = Counter(e["fault"] for r in rs for e in json.loads(r["alarms"])
                                       if e["state"] == "raised" and e["severity"] != "info")
        off = sum(1 for r in rs if json.loads(r["diagnosis_off"]))
        t.add_row(airframe or "?", str(sysid), str(len(rs)), f"{_hours(rs):.2f}",
                  ", ".join(f"{k} {n}" for k, n in sorted(faults.items())),
                  str(sum(r["missed"] for r in rs)), str(sum(r["false_alarms"] for r in rs)),
                  f"{off} flight(s)" if off else "")
    return t


def failure_lines(rows: list[dict[str, Any]]) -> list[str]:
    """One line per failed log (at most ``MAX_FAILED_LISTED``), saying why."""
    out = []
    failed = failed_logs(rows)
    for r in failed[:MAX_FAILED_LISTED]:
        if r["error"]:
            out.append(f"{r['log']}: {r['error']}")
            continue
        rs = [x for x in rows if x["log"] == r["log"]]
        why = [f"sys{x['sysid']} missed {x['missed']}" for x in rs if x["missed"]]
        why += [f"sys{x['sysid']} {x['false_alarms']} false alarm(s)" for x in rs if x["false_alarms"]]
        why += json.loads(r["wrong_counts"])
        out.append(f"{r['log']}: " + "; ".join(why))
    if len(failed) > MAX_FAILED_LISTED:
        out.append(f"... and {len(failed) - MAX_FAILED_LISTED} more failed logs (all in the output)")
    return out
