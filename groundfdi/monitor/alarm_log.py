"""The monitor's alarm log: every record on disk before anybody is shown it.

Each record is written and flushed to the OS at once (a crash of the monitor
loses none); the fsync that guards against a crash of the machine itself runs
in a thread just after (``sync_soon``), so a slow disk never holds up an alarm
or the other aircraft's packets. Records written while an fsync runs are
covered by another one started when it ends. A full or failing disk must not
stop alarms being shown and sent: fsync errors are swallowed.
"""

from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path
from typing import Any

from ..events import Event
from ..sinks import JsonlAlarmLog


class DurableAlarmLog:
    """JSONL alarm records with a ``unix`` time; fsync'd off the event loop."""

    def __init__(self, path: str | Path, fsync: bool = True) -> None:
        self._log = JsonlAlarmLog(path, fsync=False)
        self.path = self._log.path
        self._fsync = fsync
        self._syncing = False
        self._dirty = False
        self.fsync_s = 0.0  # time the fsyncs took (off the loop), total and worst
        self.fsync_max_s = 0.0

    def write_events(self, events: list[Event], unix: float) -> None:
        for ev in events:
            rec = ev.to_dict()
            rec["unix"] = round(unix, 3)
            self._log.write(rec)

    def write(self, record: dict[str, Any]) -> None:
        self._log.write(record)

    def sync_soon(self) -> None:
        """fsync in a thread (inside a running loop), else here (driven by hand in tests)."""
        if not self._fsync:
            return
        self._dirty = True
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            self.sync_now()
            return
        if not self._syncing:
            self._start(loop)

    def sync_now(self) -> None:
        if self._fsync:
            t0 = time.perf_counter()
            _fsync_quiet(self._log._f.fileno())
            self._count(time.perf_counter() - t0)

    def close(self) -> None:
        self.sync_now()
        self._log.close()

    def _start(self, loop: asyncio.AbstractEventLoop) -> None:
        self._syncing = True
        self._dirty = False
        t0 = time.perf_counter()

        def done(_f: Any) -> None:
            self._syncing = False
            self._count(time.perf_counter() - t0)
            if self._dirty and not self._log._f.closed:  # records written during this fsync
                self._start(loop)

        fut = loop.run_in_executor(None, _fsync_quiet, self._log._f.fileno())
        fut.add_done_callback(done)

    def _count(self, dt: float) -> None:
        self.fsync_s += dt
        self.fsync_max_s = max(self.fsync_max_s, dt)


def _fsync_quiet(fd: int) -> None:
    try:
        os.fsync(fd)
    except OSError:
        pass
