"""Alarms out of the monitor, in this order: the alarm log (and the recording of the packets
behind them), then the alarm board, the sinks (console), and STATUSTEXT on the aircraft's own
links and every ``--statustext-out``. An alarm is in the log before anybody is shown or sent it;
the operator's acknowledgements are logged with who and when, and the alarm manager decides
what they release (``alarms.PipelineAlarms.acknowledge``)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from ..events import Event
from .alarm_log import DurableAlarmLog
from .board import AlarmBoard, AlarmEntry, ack_record
from .statustext_out import StatusEncoder, should_send


class AlarmOutput:
    def __init__(self, clock: Callable[[], float], log: DurableAlarmLog | None, recorder: Any,
                 board: AlarmBoard, sinks: list[Callable[[Event], None]], encoder: StatusEncoder,
                 outputs: list[Any], aircraft_links: dict[int, list[Any]], stats: Any, operator: str) -> None:
        self.clock = clock
        self.log = log
        self.recorder = recorder
        self.board = board
        self.sinks = sinks
        self.encoder = encoder
        self.outputs = outputs
        self.aircraft_links = aircraft_links  # sysid -> the links it was heard on (the monitor's)
        self.stats = stats
        self.operator = operator
        self._real_clock = clock is time.time

    def emit(self, events: list[Event], recv_t: float | None = None) -> None:
        """Log first, then show and send. ``recv_t``: when the packet that caused them arrived.

        The records are in the log (flushed to the OS) before anything is shown or sent; the
        fsync follows off the loop (``alarm_log``).
        """
        unix = self.clock()
        if self.recorder is not None:  # the packets behind an alarm are on disk before it is
            self.recorder.flush()
        if self.log is not None:
            self.log.write_events(events, unix)
        self._release(events, recv_t, unix)
        if self.log is not None:
            self.log.sync_soon()

    def _release(self, events: list[Event], recv_t: float | None, unix: float) -> None:
        """Show and send events already in the log."""
        stats = self.stats
        for ev in events:
            self.board.apply(ev, unix)
            for s in self.sinks:
                try:
                    s(ev)
                except Exception:
                    stats.handle_errors += 1
            if should_send(ev):
                data = self.encoder.statustext(ev)
                for link in self.aircraft_links.get(ev.sysid, ()):
                    link.send(data, ev.sysid)
                for out in self.outputs:
                    out.send(data)
                stats.statustext_sent += 1
                if recv_t is not None and self._real_clock:
                    stats.latencies.append(time.time() - recv_t)

    def acknowledge(self, index: int | None, t0: float, aircraft: Callable[[int], Any],
                    route: Callable[[AlarmEntry, float], None] | None = None) -> list[AlarmEntry]:
        """The operator acknowledges alarm ``index`` (1-based as listed) or all: the bell stops,
        each acknowledgement is logged with who and when, and a latched alarm whose condition
        has cleared clears (the alarm manager decides). ``aircraft``: sysid -> Aircraft or None.
        ``route`` (sharded): hands each acknowledgement to the worker process that owns the
        aircraft, whose alarm manager decides there; what it releases comes back as events."""
        unix = self.clock()
        t_rel = unix - t0
        done = self.board.acknowledge(index, unix)
        released: list[Event] = []
        for e in done:
            ac = aircraft(e.sysid)
            if self.log is not None:
                self.log.write(ack_record(e, t_rel, unix, ac.t if ac else math.nan, self.operator))
            if route is not None:
                route(e, t_rel)
                continue
            pa = ac.alarms.get(e.pipeline) if ac is not None else None
            if pa is not None:
                released += pa.acknowledge(e.fault, e.sensor, ac.t, t_rel)
        if released:
            self.emit(released)
        elif done and self.log is not None:
            self.log.sync_now()
        return done

    def close_log(self) -> None:
        if self.log is not None:
            self.log.close()
            self.log = None
