"""The monitor's recording: a ``.tlog`` of every packet a link accepted, as heard.

Each record is the reception time (the kernel's time stamp of the datagram where there is one,
the ``recv_t`` the pipelines saw) as big-endian unix microseconds, then the frame exactly as it
arrived (signature included): the format ``telemetry.tlog.read_tlog`` reads and
``telemetry.encode.TlogWriter`` writes, so ``groundfdi replay`` of the recording runs the same
pipelines on the same messages at the same times. This is how an operator's flight becomes a
CI case.

Records are collected in memory while a reader handles a batch of datagrams and written and
flushed to the OS when the batch is done (a callback the loop runs right after the reader), and
before any alarm is logged: a crash of the monitor loses nothing it had already processed.
"""

from __future__ import annotations

import asyncio
import datetime
import struct
from pathlib import Path
from typing import BinaryIO

_US = struct.Struct(">Q")


def default_record_path(alarm_log: str | Path, now: datetime.datetime | None = None) -> Path:
    """Next to the alarm log, one file per run: ``flight.jsonl`` -> ``flight-20261217-210500.tlog``
    (UTC), as ground stations name their telemetry logs by date."""
    p = Path(alarm_log).expanduser()
    stamp = (now or datetime.datetime.now(datetime.UTC)).strftime("%Y%m%d-%H%M%S")
    return p.with_name(f"{p.stem}-{stamp}.tlog")


class TlogRecorder:
    """Appends (reception time, frame) records to ``path``; ``flush`` writes what is pending."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: BinaryIO | None = open(self.path, "ab")  # noqa: SIM115 (open for the monitor's life)
        self._pending: list[bytes] = []
        self._scheduled = False
        self.records = 0
        self.errors = 0

    def write(self, recv_t: float, frame: bytes | bytearray) -> None:
        self._pending.append(_US.pack(int(round(recv_t * 1e6))))
        self._pending.append(bytes(frame))
        self.records += 1
        if self._scheduled:
            return
        try:
            asyncio.get_running_loop().call_soon(self.flush)
            self._scheduled = True
        except RuntimeError:  # no loop (a test driving the monitor by hand): now
            self.flush()

    def flush(self) -> None:
        self._scheduled = False
        if not self._pending or self._f is None:
            return
        data = b"".join(self._pending)
        self._pending.clear()
        try:
            self._f.write(data)
            self._f.flush()
        except OSError:  # a full disk must not stop the diagnosis; counted
            self.errors += 1

    def close(self) -> None:
        self.flush()
        if self._f is not None:
            self._f.close()
            self._f = None
