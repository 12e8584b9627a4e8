"""The operator's alarm list: what is active, what is acknowledged, what cleared unseen.

Alarm-management practice (ISA-18.2 / EEMUA 191, in short): an alarm stays
prominent until the operator acknowledges it; acknowledging silences the bell
but not the alarm; an alarm that clears before it was acknowledged stays
listed (as "cleared, unacknowledged") so it cannot come and go unseen; once
cleared *and* acknowledged it moves to the history.

The board only mirrors the alarm manager's events (``critical`` and
``warning`` ones; ``info`` events go to the recent-events list only). It never
raises or clears anything itself.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

from ..alarms import CONDITION_CLEARED
from ..events import Event
from ..sinks import statustext

Key = tuple[int, str, str, str]  # sysid, pipeline, fault, sensor
BOARD_SEVERITIES = ("critical", "warning")


@dataclass
class AlarmEntry:
    """One alarm as the operator sees it."""

    sysid: int
    pipeline: str
    fault: str
    sensor: str
    severity: str
    message: str
    text: str  # the STATUSTEXT line
    estimate: dict[str, Any] = field(default_factory=dict)
    raised_t: float = math.nan  # seconds since the monitor started
    raised_unix: float = math.nan
    cleared_t: float = math.nan
    active: bool = True
    acknowledged: bool = False
    ack_unix: float = math.nan
    times_raised: int = 1
    condition_cleared: bool = False  # latched: the condition cleared, waiting for the acknowledgement

    @property
    def key(self) -> Key:
        return (self.sysid, self.pipeline, self.fault, self.sensor)

    @property
    def status(self) -> str:
        if self.active and self.condition_cleared:
            return "LATCHED"  # the condition cleared; acknowledging clears it
        if self.active:
            return "ACTIVE" if not self.acknowledged else "ACTIVE ack"
        return "CLEARED unack" if not self.acknowledged else "cleared"


class AlarmBoard:
    def __init__(self, history: int = 50, recent: int = 200) -> None:
        self.entries: dict[Key, AlarmEntry] = {}
        self.history: deque[AlarmEntry] = deque(maxlen=history)
        self.recent: deque[tuple[float, Event]] = deque(maxlen=recent)  # (unix, event), all events

    def apply(self, ev: Event, unix: float) -> AlarmEntry | None:
        """Mirror one event; returns the entry it touched (None for info events)."""
        self.recent.append((unix, ev))
        if ev.fault == CONDITION_CLEARED:  # the alarm manager's note on a latched alarm
            latched = self.entries.get((ev.sysid, ev.pipeline, ev.evidence.get("alarm", ""), ev.sensor))
            if latched is not None:
                latched.condition_cleared = True
            return latched
        if ev.severity not in BOARD_SEVERITIES:
            return None
        key: Key = (ev.sysid, ev.pipeline, ev.fault, ev.sensor)
        e = self.entries.get(key)
        if ev.state == "raised":
            if e is None:
                e = self.entries[key] = AlarmEntry(
                    ev.sysid, ev.pipeline, ev.fault, ev.sensor, ev.severity, ev.message,
                    statustext(ev), dict(ev.estimate), ev.t, unix)
            else:  # raised again (before or after it was acknowledged): prominent again
                e.times_raised += 1
                e.severity, e.message, e.text = ev.severity, ev.message, statustext(ev)
                e.estimate = dict(ev.estimate)
                e.raised_t, e.raised_unix = ev.t, unix
                e.cleared_t = math.nan
                e.active = True
                e.condition_cleared = False
                e.acknowledged = False
                e.ack_unix = math.nan
            return e
        if e is None:
            return None
        e.active = False
        e.cleared_t = ev.t
        if e.acknowledged:
            self._retire(e)
        return e

    def copy(self) -> AlarmBoard:
        """A copy the loop does not change (the sharded monitor draws it in a thread)."""
        c = AlarmBoard(self.history.maxlen or 0, self.recent.maxlen or 0)
        c.entries = {k: replace(e) for k, e in self.entries.items()}
        c.history.extend(self.history)
        c.recent.extend(self.recent)
        return c

    def acknowledge(self, index: int | None, unix: float) -> list[AlarmEntry]:
        """Acknowledge one listed alarm (1-based, as shown) or all (``None``).

        Returns the entries acknowledged now (already acknowledged ones are skipped)."""
        vis = self.visible()
        if index is not None:
            vis = vis[index - 1 : index] if 1 <= index <= len(vis) else []
        done = []
        for e in vis:
            if e.acknowledged:
                continue
            e.acknowledged = True
            e.ack_unix = unix
            done.append(e)
            if not e.active:
                self._retire(e)
        return done

    def _retire(self, e: AlarmEntry) -> None:
        self.entries.pop(e.key, None)
        self.history.appendleft(e)

    def visible(self) -> list[AlarmEntry]:
        """Listed alarms, most urgent first: unacknowledged active (critical before
        warning), cleared-unacknowledged, then acknowledged active; newest first."""
        def rank(e: AlarmEntry) -> tuple[int, int, float]:
            if e.active and not e.acknowledged:
                r = 0
            elif not e.active:
                r = 1
            else:
                r = 2
            return (r, 0 if e.severity == "critical" else 1, -e.raised_unix)

        return sorted(self.entries.values(), key=rank)

    @property
    def unacknowledged(self) -> list[AlarmEntry]:
        return [e for e in self.entries.values() if not e.acknowledged]

    @property
    def ringing(self) -> bool:
        """An active alarm nobody has acknowledged: the bell rings."""
        return any(e.active and not e.acknowledged for e in self.entries.values())

    def active_for(self, sysid: int) -> list[AlarmEntry]:
        return [e for e in self.entries.values() if e.sysid == sysid and e.active]


def ack_record(e: AlarmEntry, t_rel: float, unix: float, time_boot_s: float, by: str) -> dict[str, Any]:
    """The JSONL record of an acknowledgement (the event shape, state "acknowledged"), with who."""
    return {
        "t": round(t_rel, 3),
        "time_boot_s": round(time_boot_s, 3) if time_boot_s == time_boot_s else None,
        "sysid": e.sysid,
        "pipeline": e.pipeline,
        "fault": e.fault,
        "sensor": e.sensor,
        "state": "acknowledged",
        "severity": e.severity,
        "message": f"acknowledged by {by} ({_ack_state(e)})",
        "estimate": {},
        "evidence": {"raised_t": round(e.raised_t, 3), "by": by},
        "unix": round(unix, 3),
    }


def _ack_state(e: AlarmEntry) -> str:
    if not e.active:
        return "already cleared"
    return "condition cleared: alarm clears" if e.condition_cleared else "still active"
