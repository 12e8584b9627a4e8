"""The ingest side of the sharded monitor (``monitor --workers N``; the workers are ``worker``).

The ingest process keeps what must be central: the sockets, the header checks and signature
verification (``links``, ``ingest``), the recording of accepted frames, the alarms out (log
first, board, console, STATUSTEXT: ``alarm_out``), our HEARTBEAT and the dashboard. Every
accepted frame goes, unparsed, with its receive time, to the worker that owns its system id
(``sysid % N``): frames are collected while a reader handles its batch of datagrams and handed
over ``COALESCE_S`` after the first of them, pickled, at most ``BATCH_MAX`` frames a message, on a
``multiprocessing.Pipe`` per worker that the loop writes itself (an asyncio write transport, in
``multiprocessing.Connection``'s framing: no feeder thread, no lock; measured cheaper than a
``multiprocessing.Queue``, whose feeder thread cost a lock hand-over per batch). What a worker has
not read yet waits in its pipe (1 MB asked of the kernel) and then in the transport's buffer; past
``WRITE_BUFFER_MAX`` bytes a worker that fell behind loses the newest frames, counted in
``ShardPool.dropped``: the ingest never blocks on it nor grows without bound.

What comes back (``worker.WorkerReport``, over a pipe read by the loop) is applied in the order
each worker sent it: new aircraft and the router's warnings, what the routers learnt (ground
stations and systems not diagnosed, for ``ingest.Admission``), the events (emitted as the
in-process monitor emits them, with the packet's receive time: the STATUSTEXT latency), frames
to send (rate requests: re-packed with the monitor's own sequence and signing), snapshots of the
aircraft for the dashboard (``snapshot``). The events of one aircraft keep their order; those
of aircraft of different workers are emitted as their reports arrive.

A worker that dies is reported (one warning line, and one info event per aircraft it owned:
``worker_restarted``), its aircraft are shown stale, and it is started again: its aircraft start
over (the new worker re-learns them from their next packets, as after a reboot). Alarms they had
raised stay on the board until acknowledged. ``stop`` hands each worker a stop after its last
frames, takes its last report, and joins it (terminate, then kill, if it does not end).
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import math
import multiprocessing as mp
import pickle
import struct
import time
from array import array
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..events import Event
from .board import AlarmEntry
from .render_budget import REFRESH_S
from .worker import ACK, FRAMES, STOP, WorkerReport, WorkerSpec, worker_main

BATCH_MAX = 256  # frames per message to a worker
#: frames read within this long go to a worker in one message: each write wakes the worker (a
#: context switch on a busy machine), so a few ms of frames per write, not each reader wake-up
COALESCE_S = 0.002
#: bytes waiting for a worker (its pipe full) beyond which new frames are dropped (and counted):
#: about 4 s of 50 aircraft at 50 Hz
WRITE_BUFFER_MAX = 16 << 20
PIPE_BYTES = 1 << 20  # the kernel pipe to each worker (Linux's default pipe-max-size)
_LENGTH = struct.Struct("!i")
HEADLESS_SNAPSHOT_S = 1.0  # snapshots headless (link-lost state, the summary); the dashboard's: REFRESH_S
STOP_S = 10.0  # how long a worker has to finish what it was sent, at stop, before it is terminated
RESTARTED = "worker_restarted"
RESTARTS_MAX, RESTART_WINDOW_S = 3, 30.0  # a worker that ends more often than this is not restarted


@dataclass
class _Worker:
    index: int
    proc: Any
    inq: Any
    conn: Any
    fd: int
    out: Any = None  # the asyncio write transport of ``inq`` (None until connected)
    reading: bool = True
    cpu_s: float = 0.0
    processed: int = 0


class ShardPool:
    """N worker processes for the monitor ``mon`` (a ``daemon.Monitor``)."""

    def __init__(self, mon: Any, n: int, *, dashboard: bool, request_rates: bool, measure: bool) -> None:
        self.mon = mon
        self.n = n
        self.dashboard = dashboard
        self.request_rates = request_rates
        self.measure = measure
        self.ctx = mp.get_context("forkserver")
        self.ctx.set_forkserver_preload(_preload())
        self.workers: list[_Worker] = []
        self._pending: list[list[tuple[bytes, float]]] = [[] for _ in range(n)]
        self._scheduled = False
        self._parser = mavlink2.MAVLink(None)
        self.stopping = False
        self.dropped = 0  # frames lost because a worker fell WRITE_BUFFER_MAX bytes behind
        self.restarts = 0
        self.cpu_s = 0.0  # process time of workers that ended (restarted or stopped)
        self._ends: dict[int, list[float]] = {}  # worker -> when it ended, recently
        self.given_up: set[int] = set()  # workers that kept ending, not restarted
        self._tasks: set[asyncio.Future[Any]] = set()

    # ------------------------------------------------------------------ processes
    async def start(self) -> None:
        self.workers = [self._spawn(i) for i in range(self.n)]
        for w in self.workers:
            await self._connect(w)

    async def _connect(self, w: _Worker) -> None:
        """The loop writes the worker's pipe itself (no feeder thread): whole messages in
        ``multiprocessing.Connection``'s framing, buffered by the transport while the pipe is full."""
        with contextlib.suppress(OSError):  # room for a burst in the kernel (Linux: F_SETPIPE_SZ)
            fcntl.fcntl(w.inq.fileno(), getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
        w.out, _ = await asyncio.get_running_loop().connect_write_pipe(asyncio.Protocol, w.inq)

    def _spawn(self, i: int) -> _Worker:
        mon = self.mon
        frames_in, inq = self.ctx.Pipe(duplex=False)
        reader, writer = self.ctx.Pipe(duplex=False)
        spec = WorkerSpec(i, self.n, mon.config, mon.t0, REFRESH_S if self.dashboard else HEADLESS_SNAPSHOT_S,
                          self.dashboard, self.request_rates, self.measure,
                          sorted(mon.router.gcs), dict(mon.router.not_diagnosed))
        proc = self.ctx.Process(target=worker_main, args=(spec, frames_in, writer), name=f"groundfdi-worker-{i}",
                                daemon=True)
        proc.start()
        writer.close()
        frames_in.close()
        w = _Worker(i, proc, inq, reader, reader.fileno())
        with contextlib.suppress(OSError):  # a worker never waits on a report while the loop is busy
            fcntl.fcntl(w.fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
        loop = asyncio.get_running_loop()
        loop.add_reader(w.fd, self._read, w)
        loop.add_reader(proc.sentinel, self._exited, w)
        return w

    async def stop(self) -> None:
        self.stopping = True
        self.flush()
        running = [w for i, w in enumerate(self.workers) if i not in self.given_up]
        for w in running:
            self._send(w, (STOP,))
        loop = asyncio.get_running_loop()
        end = loop.time() + STOP_S
        while any(w.proc.is_alive() for w in running) and loop.time() < end:
            await asyncio.sleep(0.02)
        for w in running:
            if w.proc.is_alive():
                w.proc.terminate()
                w.proc.join(1.0)
            if w.proc.is_alive():
                w.proc.kill()
            w.proc.join(1.0)
            self._close(w)

    def _close(self, w: _Worker) -> None:
        loop = asyncio.get_running_loop()
        self._read(w)  # what it sent before it ended
        if w.reading:
            loop.remove_reader(w.fd)
            w.reading = False
        loop.remove_reader(w.proc.sentinel)
        self.cpu_s += w.cpu_s
        w.cpu_s = 0.0
        w.conn.close()
        if w.out is not None:
            if not w.out.is_closing():  # (closed already when the worker's end went first)
                w.out.abort()  # frames still buffered for a dead worker are dropped (and closes the pipe)
        else:
            w.inq.close()

    def _exited(self, w: _Worker) -> None:
        if w.proc.is_alive():
            return
        if self.stopping:  # stop() joins it
            asyncio.get_running_loop().remove_reader(w.proc.sentinel)
            return
        w.proc.join(0)
        self._close(w)
        mon = self.mon
        owned = sorted(s for s, a in mon.router.aircraft.items() if getattr(a, "worker", -1) == w.index)
        line = (f"worker {w.index} (sys {', '.join(map(str, owned)) or 'none yet'}) ended (exit code "
                f"{w.proc.exitcode}): restarted; its aircraft start over (their pipelines re-learn)")
        mon.warnings.append(line)
        mon._print_warning(line)
        self.restarts += 1
        unix = time.time()
        ends = self._ends.setdefault(w.index, [])
        ends[:] = [t for t in ends if unix - t < RESTART_WINDOW_S] + [unix]
        for s in owned:
            snap = mon.router.aircraft[s]
            snap.stop_diagnosis("its worker restarted")
            mon.emit([Event(unix - mon.t0, snap.t, s, "link", RESTARTED, "", "raised", "info",
                            f"sys{s}: diagnosis restarted (worker process {w.index} ended, exit code "
                            f"{w.proc.exitcode}); the pipelines re-learn from the next packets")])
        if len(ends) > RESTARTS_MAX:  # it ends as soon as it starts: restarting would only spin
            line = (f"worker {w.index} ended {len(ends)} times in {RESTART_WINDOW_S:.0f} s: not restarted; "
                    f"system ids {w.index} modulo {self.n} are not diagnosed")
            mon.warnings.append(line)
            mon._print_warning(line)
            self.given_up.add(w.index)
            return
        self.workers[w.index] = nw = self._spawn(w.index)
        self._tasks.add(t := asyncio.ensure_future(self._connect(nw)))
        t.add_done_callback(self._tasks.discard)

    # ------------------------------------------------------------------ frames in
    def frame(self, link: Any, addr: Any, frame: bytes, sysid: int, recv_t: float) -> None:
        """A frame a link accepted (``links.Link.on_frame``): recorded, then queued for its worker."""
        mon = self.mon
        if mon.recorder is not None:
            mon.recorder.write(recv_t, frame)
        if link is not None:
            mon._note_link(sysid, link)
        self._pending[sysid % self.n].append((frame, recv_t))
        if not self._scheduled:
            self._scheduled = True
            asyncio.get_running_loop().call_later(COALESCE_S, self.flush)

    def flush(self) -> None:
        """Hand each worker its frames of the batch just read, ``BATCH_MAX`` a message; a worker
        whose pipe and write buffer hold ``WRITE_BUFFER_MAX`` bytes already loses them (counted)."""
        self._scheduled = False
        for i, w in enumerate(self.workers):
            batch = self._pending[i]
            if not batch:
                continue
            self._pending[i] = []
            if i in self.given_up or w.out is None or w.out.get_write_buffer_size() > WRITE_BUFFER_MAX:
                self.dropped += len(batch)
                continue
            for k in range(0, len(batch), BATCH_MAX):
                self._send(w, (FRAMES, batch[k:k + BATCH_MAX]))

    def _send(self, w: _Worker, item: tuple[Any, ...]) -> None:
        if w.out is None or w.out.is_closing():
            return
        data = pickle.dumps(item, pickle.HIGHEST_PROTOCOL)
        w.out.write(_LENGTH.pack(len(data)) + data)  # multiprocessing.Connection's framing

    def acknowledge(self, e: AlarmEntry, t_rel: float) -> None:
        """Route the operator's acknowledgement to the worker that owns the aircraft."""
        self._send(self.workers[e.sysid % self.n], (ACK, e.sysid, e.pipeline, e.fault, e.sensor, t_rel))

    def backlog(self) -> int:
        """Frames read but not yet handed to a worker (the ingest's own lag)."""
        return sum(len(b) for b in self._pending)

    def cpu_seconds(self) -> float:
        """Process time of all workers so far (as last reported)."""
        return self.cpu_s + sum(w.cpu_s for w in self.workers)

    # ------------------------------------------------------------------ reports back
    def _read(self, w: _Worker) -> None:
        if not w.reading:
            return
        try:
            while w.conn.poll():
                self._take(w, w.conn.recv())
        except (EOFError, OSError):
            asyncio.get_running_loop().remove_reader(w.fd)
            w.reading = False

    def _take(self, w: _Worker, rep: WorkerReport) -> None:
        mon = self.mon
        router = mon.router
        for snap in rep.new:
            router.aircraft[snap.sysid] = snap
            mon._on_new(snap)
        if rep.warnings:
            router.warnings += rep.warnings
            mon._take_router_warnings()
        router.gcs.update(rep.gcs)
        router.not_diagnosed.update(rep.not_diagnosed)
        for evs, recv_t in rep.events:
            mon.emit(evs, recv_t)
        for sysid, data in rep.sends:  # our sequence counter and signing, not the worker's
            m = self._parser.decode(bytearray(data))
            mon._send_to(sysid, bytes(m.pack(mon.encoder.mav)))
        if rep.snapshots is not None:
            for snap in rep.snapshots:
                router.aircraft[snap.sysid] = snap
                (mon.lost.add if snap.lost else mon.lost.discard)(snap.sysid)
        if not math.isnan(rep.cpu_s):
            w.cpu_s = rep.cpu_s
        stats = mon.stats
        stats.processed += rep.processed
        stats.handle_errors += rep.handle_errors
        w.processed += rep.processed
        if rep.latency:
            pairs = array("d")
            pairs.frombytes(rep.latency)
            stats.packet_recv.extend(pairs[0::2])
            stats.packet_latency.extend(pairs[1::2])


def _preload() -> list[str]:
    """What multiprocessing's fork server imports once, before it forks the workers: the worker
    and the built-in pipelines (seconds of imports a worker, or its restart, does not repeat)."""
    import pkgutil

    from .. import pipelines

    names = [f"{pipelines.__name__}.{m.name}" for m in pkgutil.iter_modules(pipelines.__path__)]
    return ["groundfdi.monitor.worker", *names]
