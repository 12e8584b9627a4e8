"""Where events go: the JSONL alarm log, the console, STATUSTEXT.

- ``JsonlAlarmLog``: append-only, one JSON object per line, flushed and
  fsync'd per event, so a crash loses nothing already raised. Opening an
  existing log appends; a torn last line from a crash is left as is (readers
  skip it, see ``read_jsonl``).
- ``ConsoleSink``: one rich line per event.
- ``statustext``: the 50-character text and ``MAV_SEVERITY`` of an event, e.g.
  ``FDI AIRSPEED FAULT sys1 +6.8m/s R1+R2``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, TextIO

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .alarms import CONDITION_CLEARED
from .events import Event

STATUSTEXT_LEN = 50

_SEVERITY = {
    ("critical", "raised"): mavlink2.MAV_SEVERITY_CRITICAL,
    ("warning", "raised"): mavlink2.MAV_SEVERITY_WARNING,
    ("info", "raised"): mavlink2.MAV_SEVERITY_INFO,
    ("critical", "cleared"): mavlink2.MAV_SEVERITY_NOTICE,
    ("warning", "cleared"): mavlink2.MAV_SEVERITY_NOTICE,
    ("info", "cleared"): mavlink2.MAV_SEVERITY_INFO,
}

_FAULT_WORD = {
    "airspeed_sensor": "AIRSPEED",
    "aoa_sensor": "AOA",
    "sideslip_sensor": "SIDESLIP",
    "left_elevon_stuck": "L ELEVON STUCK",
    "right_elevon_stuck": "R ELEVON STUCK",
    "gps": "GPS VEL",
    "propulsion": "PROPULSION",
}


def mav_severity(ev: Event) -> int:
    return _SEVERITY.get((ev.severity, ev.state), mavlink2.MAV_SEVERITY_INFO)


def statustext(ev: Event) -> str:
    """At most 50 ASCII characters: FDI <WHAT> <FAULT|CLEAR|...> sys<N> <detail>."""
    word = _FAULT_WORD.get(ev.fault, ev.fault.upper().replace("_", " "))
    if ev.state == "cleared":
        kind = "CLEAR"
    elif ev.severity == "critical":
        kind = "FAULT"
    elif ev.severity == "warning":
        kind = "WARN"
    else:
        kind = "INFO"
    if ev.fault in ("left_elevon_stuck", "right_elevon_stuck"):
        head = f"FDI {word}" if kind == "FAULT" else f"FDI {word} {kind}"
    else:
        head = f"FDI {word} {kind}"
    text = f"{head} sys{ev.sysid}"
    if ev.short and ev.state == "raised":
        text += " " + ev.short
    text = text.encode("ascii", "replace").decode()
    return text[:STATUSTEXT_LEN]


class JsonlAlarmLog:
    def __init__(self, path: str | Path, fsync: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: TextIO = open(self.path, "a", encoding="utf-8")
        self._fsync = fsync

    def write(self, record: dict[str, Any]) -> None:
        self._f.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._f.flush()
        if self._fsync:
            os.fsync(self._f.fileno())

    def __call__(self, ev: Event) -> None:
        self.write(ev.to_dict())

    def close(self) -> None:
        self._f.close()


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    """All complete records of a JSONL log (a torn last line is skipped)."""
    out = []
    for line in Path(path).read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def headline(ev: Event) -> tuple[str, str, str]:
    """(state, fault, message) as shown to the operator: a latched alarm's ``condition_cleared``
    note reads as the alarm itself, "latched"."""
    if ev.fault == CONDITION_CLEARED:
        fault = ev.evidence.get("alarm", ev.fault)
        return "latched", fault, ev.message.removeprefix(f"{fault} ")
    return ev.state, ev.fault, ev.message


class ConsoleSink:
    STYLE = {"critical": "bold white on red", "warning": "bold black on yellow", "info": "cyan"}

    def __init__(self, console: Any = None) -> None:
        if console is None:
            from rich.console import Console

            console = Console(stderr=True)
        self.console = console

    def __call__(self, ev: Event) -> None:
        style = self.STYLE.get(ev.severity, "") if ev.state == "raised" else "green"
        est = ", ".join(f"{k}={v}" for k, v in ev.to_dict()["estimate"].items())
        label, fault, msg = headline(ev)
        self.console.print(
            f"[{style}]{label.upper():7s}[/] t={ev.t:8.1f}s sys{ev.sysid} {ev.pipeline}/{fault}"
            f" {ev.sensor}: {msg}" + (f" ({est})" if est else ""),
            highlight=False,
        )
