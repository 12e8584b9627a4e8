"""The live monitor: links in, the same Router/Aircraft as replay, alarms out.

asyncio, one thread. Per link a reader (``links.Link``: a UDP socket drained by
a loop reader, a stream reader, or a serial thread handing bytes to the loop)
parses frames and calls ``Monitor.dispatch``. A message of an aircraft with
nothing waiting is handled at once (``Aircraft.handle``, exactly as replay
does); in a burst (the reader finds many datagrams waiting) messages go to
their aircraft's bounded queue, drained by that aircraft's own worker task, so
the socket is emptied first and the aircraft take turns. A housekeeping task steps the
periodic pipelines of silent aircraft (``Aircraft.tick``) and watches for link
loss; a heartbeat task sends our HEARTBEAT at 1 Hz on every link and output.

Every accepted message is first appended to the recording (``record``: a .tlog at
reception times, flushed per reader batch and before any alarm). Every event
goes, in this order: the JSONL alarm log (written and flushed to the OS), then
the alarm board (dashboard), the console, and STATUSTEXT on the aircraft's own
links and every ``--statustext-out``. An alarm is therefore in
the log before anybody is shown or sent it, and a crash of the monitor loses
none; the log's fsync (against a crash of the machine) follows in a thread.

Sharded (``workers`` > 0, ``monitor --workers N``): this process keeps the links, the recording,
the alarms out and the dashboard; the aircraft's pipelines run in N worker processes by system
id (``shard``, ``worker``), through the same ``Router``/``Aircraft``.

Times: ``recv_t`` is the wall clock at reception (the aircraft's time base
follows its boot clock as in replay); event ``t`` is seconds since the
monitor started.
"""

from __future__ import annotations

import asyncio
import gc
import getpass
import time
from array import array
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..aircraft import Aircraft
from ..events import Event
from ..profile import MonitorConfig
from ..router import Router
from .alarm_log import DurableAlarmLog
from .alarm_out import AlarmOutput
from .board import AlarmBoard, AlarmEntry
from .housekeeping import link_watch, preload, set_latching
from .ingest import Admission
from .links import Link
from .rate_requests import RateRequester
from .record import TlogRecorder
from .shard import ShardPool
from .signing import load_signing_key
from .statustext_out import StatusEncoder
from .udp import UdpOut

QUEUE_MAX = 50_000  # messages waiting per aircraft before new ones are dropped (and counted)
#: messages an aircraft's worker handles before the readers and the other aircraft get a turn
#: (a few ms of pipeline work, so the sockets are drained before a flood fills them)
WORKER_BATCH = 64
HOUSEKEEPING_S = 0.25
HEARTBEAT_S = 1.0


@dataclass
class MonitorStats:
    """Counters and latencies for the dashboard and the load benchmark."""

    processed: int = 0
    queue_dropped: int = 0
    handle_errors: int = 0
    statustext_sent: int = 0
    heartbeats_sent: int = 0
    max_backlog: int = 0
    frames: Any = None  # the dashboard's FrameStats, when it was shown
    #: seconds from a packet's reception (kernel time stamp where there is one) to the
    #: STATUSTEXT it caused being sent (real clock only)
    latencies: deque[float] = field(default_factory=lambda: deque(maxlen=100_000))
    #: receive times and seconds from reception to handled of every packet, with ``measure``
    #: (flat arrays: millions of tuples would make the garbage collector pause the loop)
    packet_recv: array = field(default_factory=lambda: array("d"))
    packet_latency: array = field(default_factory=lambda: array("d"))


class Monitor:
    """The daemon. ``await start()``, then ``await run(...)`` (or drive ``dispatch`` and
    ``housekeeping`` by hand in tests), then ``await stop()``."""

    def __init__(
        self,
        config: MonitorConfig,
        connect: Iterable[str] = (),
        statustext_out: Iterable[str] | None = None,
        alarm_log: str | Path | None = None,
        *,
        allow_remote: bool = False,
        signing_key: bytes | None = None,
        require_signing: bool | None = None,
        sinks: Iterable[Callable[[Event], None]] = (),
        clock: Callable[[], float] = time.time,
        queue_max: int = QUEUE_MAX,
        fsync: bool = True,
        measure: bool = False,
        request_rates: bool | None = None,
        record: str | Path | None = None,
        workers: int | None = None,
        dashboard: bool = False,
    ) -> None:
        self.config = config
        self.clock = clock
        self.t0 = clock()
        if signing_key is None and config.signing_key_file:
            signing_key = load_signing_key(_relative_to(config.signing_key_file, config.path))
        self.signing_key = signing_key
        self.require_signing = config.require_signing if require_signing is None else require_signing
        if self.require_signing and signing_key is None:
            raise ValueError("require_signing is set but no signing key (signing_key_file) is given")
        self.router = Router(config, on_new=self._on_new)
        self.router.gcs.add(config.source_system)  # our own frames looping back are not aircraft
        # a config that names its aircraft and adopts no stranger (sysid 0 is never named): the
        # links drop other system ids from their header, before parsing (``ingest.Admission``)
        self.admission = None if config.adopts(0) else Admission(
            (int(k) for k in config.aircraft), self.router.gcs, self.router.not_diagnosed)
        n = config.workers if workers is None else workers
        ask = config.request_rates if request_rates is None else request_rates
        self._real_clock = clock is time.time
        self._measure = measure and self._real_clock
        #: ``monitor --workers N``: the aircraft's pipelines in N processes (``shard``, ``worker``)
        self.pool = ShardPool(self, n, dashboard=dashboard, request_rates=bool(ask),
                              measure=self._measure) if n > 0 else None
        self.links = [Link(u, self.dispatch, signing_key=signing_key,
                           require_signing=self.require_signing, allow_remote=allow_remote,
                           clock=clock, admission=self.admission,
                           on_frame=self.pool.frame if self.pool else None) for u in connect]
        outs = list(config.statustext_out if statustext_out is None else statustext_out)
        self.outputs = [UdpOut(u) for u in outs]
        self.encoder = StatusEncoder(config.source_system, config.source_component, signing_key)
        path = alarm_log if alarm_log is not None else config.alarm_log
        self.recorder = TlogRecorder(record) if record else None  # every packet accepted (``record``)
        self.board = AlarmBoard()
        self.sinks = list(sinks)
        self.stats = MonitorStats()
        self.aircraft_links: dict[int, list[Link]] = {}
        self.out = AlarmOutput(clock, DurableAlarmLog(path, fsync) if path else None, self.recorder, self.board,
                               self.sinks, self.encoder, self.outputs, self.aircraft_links, self.stats,
                               config.operator or _login_name())
        self.lost: set[int] = set()
        self.created: dict[int, float] = {}  # sysid -> when first heard (a HEARTBEAT is not handled)
        self.warnings: list[str] = []
        self._router_warnings = 0  # how many of the router's warnings are in ``warnings``
        self._queues: dict[int, asyncio.Queue[tuple[Any, float]]] = {}
        self._tasks: list[asyncio.Task[Any]] = []
        self._running = False
        self._queue_max = queue_max
        self._new_callbacks: list[Callable[[Aircraft], None]] = []
        self.rates: RateRequester | None = (  # sharded: each worker asks for its own aircraft
            RateRequester(self.encoder.mav, config.source_system, self._send_to, self.emit, self.t0)
            if ask and self.pool is None else None)

    # ------------------------------------------------------------------ lifecycle
    def preload(self) -> None:  # every configured profile loaded now (``housekeeping.preload``)
        preload(self.router, self.config)

    async def start(self) -> None:
        if self.pool is None:  # sharded: each worker loads them itself
            self.preload()
        gc.collect()
        gc.freeze()  # what start-up built (profiles, pipelines, imports) is never scanned again
        self.t0 = self.clock()  # event times count from here
        if self.rates is not None:
            self.rates.t0 = self.t0
        for link in self.links:
            await link.open()
        for out in self.outputs:
            await out.open()
        if self.pool is not None:
            await self.pool.start()
        self._running = True
        for ac in self.router.aircraft.values():
            self._start_worker(ac)
        self._tasks.append(asyncio.create_task(self._housekeeping_loop(), name="housekeeping"))
        self._tasks.append(asyncio.create_task(self._heartbeat_loop(), name="heartbeat"))

    async def run(self, stop: asyncio.Event | None = None, duration: float | None = None) -> None:
        """Run until ``stop`` is set or ``duration`` seconds have passed."""
        stop = stop or asyncio.Event()
        try:
            await asyncio.wait_for(stop.wait(), timeout=duration)
        except TimeoutError:
            pass

    async def stop(self) -> None:
        self._running = False
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):
                pass
        self._tasks.clear()
        if self.pool is not None:  # the workers finish their queues: their last alarms go out
            await self.pool.stop()
        for link in self.links:
            await link.close()
        for out in self.outputs:
            await out.close()
        self.out.close_log()
        if self.recorder is not None:
            self.recorder.close()

    def on_new_aircraft(self, fn: Callable[[Aircraft], None]) -> None:
        self._new_callbacks.append(fn)

    # ------------------------------------------------------------------ ingest
    def dispatch(self, link: Link | None, addr: Any, msg: Any, recv_t: float) -> None:
        """A message accepted by a link: queue it for its aircraft's worker, or (a new
        system id, or no workers running) route it at once."""
        if self.recorder is not None:
            self.recorder.write(recv_t, msg.get_msgbuf())
        sysid = msg.get_srcSystem()
        q = self._queues.get(sysid)
        if q is not None:
            if link is not None:
                self._note_link(sysid, link)
            if q.empty() and (link is None or not link.burst):
                # nothing waiting: handle it now, in order, without a trip through the queue
                # (half the per-message cost); in a burst the reader drains the socket first
                # and the aircraft workers take turns
                self._handle(self.router.aircraft[sysid], msg, recv_t)
                if self.rates is not None:
                    self.rates.observe(self.router.aircraft[sysid], msg, recv_t)
                return
            if q.qsize() >= self._queue_max:
                self.stats.queue_dropped += 1
                return
            q.put_nowait((msg, recv_t))
            if self.rates is not None:
                self.rates.observe(self.router.aircraft[sysid], msg, recv_t)
            return
        try:
            events = self.router.route(msg, recv_t, recv_t - self.t0)
        except Exception:  # a decoder bug on one odd message must not stop the monitor
            self.stats.handle_errors += 1
            return
        self.stats.processed += 1
        if len(self.router.warnings) > self._router_warnings:  # a stranger, a quadrotor, ...
            self._take_router_warnings()
        if link is not None and sysid in self.router.aircraft:
            self._note_link(sysid, link)
        if events:
            self.emit(events, recv_t)
        if self.rates is not None and sysid in self.router.aircraft:
            self.rates.observe(self.router.aircraft[sysid], msg, recv_t)

    def _note_link(self, sysid: int, link: Link) -> None:
        lst = self.aircraft_links.setdefault(sysid, [])
        if link not in lst:
            lst.append(link)

    def _on_new(self, ac: Aircraft) -> None:
        """A new aircraft: ``ac`` here, or its snapshot from a worker process (sharded)."""
        self.created[ac.sysid] = self.clock()
        self._take_router_warnings()
        if self.pool is None:
            set_latching(ac, self.config)
            if self._running:
                self._start_worker(ac)
        for fn in self._new_callbacks:
            fn(ac)

    def _take_router_warnings(self) -> None:
        for w in self.router.warnings[self._router_warnings:]:
            self.warnings.append(w)
            self._print_warning(w)
        self._router_warnings = len(self.router.warnings)

    def _start_worker(self, ac: Aircraft) -> None:
        if ac.sysid in self._queues:
            return
        q: asyncio.Queue[tuple[Any, float]] = asyncio.Queue()
        self._queues[ac.sysid] = q
        self._tasks.append(asyncio.create_task(self._worker(ac, q), name=f"sys{ac.sysid}"))

    def _handle(self, ac: Aircraft, msg: Any, recv_t: float) -> None:
        """One message through its aircraft's pipelines (exactly as replay), alarms out."""
        stats = self.stats
        try:
            events = ac.handle(msg, recv_t, recv_t - self.t0)
        except Exception:
            stats.handle_errors += 1
            return
        stats.processed += 1
        if events:
            self.emit(events, recv_t)
        if self._measure:
            stats.packet_recv.append(recv_t)
            stats.packet_latency.append(time.time() - recv_t)

    async def _worker(self, ac: Aircraft, q: asyncio.Queue[tuple[Any, float]]) -> None:
        """Drains the aircraft's queue when messages arrive faster than they are handled."""
        stats = self.stats
        handle = self._handle
        while True:
            item = await q.get()
            n = q.qsize()
            if n > stats.max_backlog:
                stats.max_backlog = n
            batch = [item]
            for _ in range(min(n, WORKER_BATCH - 1)):
                batch.append(q.get_nowait())
            for msg, recv_t in batch:
                handle(ac, msg, recv_t)
            await asyncio.sleep(0)  # let the other aircraft and the readers in

    def backlog(self) -> int:
        if self.pool is not None:
            return self.pool.backlog()
        return sum(q.qsize() for q in self._queues.values())

    # ------------------------------------------------------------------ housekeeping
    async def _housekeeping_loop(self) -> None:
        while True:
            await asyncio.sleep(HOUSEKEEPING_S)
            try:
                self.housekeeping()
            except Exception:
                self.stats.handle_errors += 1

    def housekeeping(self, now: float | None = None) -> None:
        """Link-loss watch and periodic pipeline steps of silent aircraft (``housekeeping.link_watch``)."""
        now = self.clock() if now is None else now
        if self.pool is None:
            link_watch(self.router.aircraft.values(), self.lost, self.created, self.config.link_lost_s, now,
                       now - self.t0, self.emit, lambda sysid: bool((q := self._queues.get(sysid)) and q.qsize()))
        if self.rates is not None:
            self.rates.poll(now)

    async def _heartbeat_loop(self) -> None:
        while True:
            try:
                self.send_heartbeat()
            except Exception:
                self.stats.handle_errors += 1
            await asyncio.sleep(HEARTBEAT_S)

    def _send_to(self, sysid: int, data: bytes) -> None:
        """A frame for one aircraft, on every link it was heard on."""
        for link in self.aircraft_links.get(sysid, ()):
            link.send(data, sysid)

    def send_heartbeat(self) -> None:
        data = self.encoder.heartbeat()
        for link in self.links:
            link.send(data)
        for out in self.outputs:
            out.send(data)
        self.stats.heartbeats_sent += 1

    # ------------------------------------------------------------------ alarms out
    def emit(self, events: list[Event], recv_t: float | None = None) -> None:
        """Log first, then show and send (``alarm_out.AlarmOutput.emit``)."""
        self.out.emit(events, recv_t)

    def acknowledge(self, index: int | None = None) -> list[AlarmEntry]:
        """The operator acknowledges alarm ``index`` (1-based as listed) or all
        (``alarm_out.AlarmOutput.acknowledge``)."""
        return self.out.acknowledge(index, self.t0, self.router.aircraft.get,
                                    self.pool.acknowledge if self.pool is not None else None)

    @property
    def log(self) -> DurableAlarmLog | None:
        return self.out.log

    def _print_warning(self, w: str) -> None:
        for s in self.sinks:
            con = getattr(s, "console", None)
            if con is not None:
                con.print(f"[yellow]warning:[/] {w}", highlight=False)
                return


def _login_name() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name (a container without a passwd entry)
        return "operator"


def _relative_to(path: str, config_path: str) -> Path:
    p = Path(path).expanduser()
    if not p.is_absolute() and config_path:
        cand = Path(config_path).parent / p
        if cand.exists() or not p.exists():
            return cand
    return p
