"""A worker process of the sharded monitor (``monitor --workers N``; the ingest side is ``shard``).

Worker ``i`` of ``N`` owns the aircraft whose system id is ``i`` modulo ``N``. It receives the
frames the ingest process accepted (header checks, signature, recording done there), in batches
of (frame bytes, receive time), parses them (pymavlink) and routes them through its own
``Router``/``Aircraft`` exactly as the in-process monitor does (``Router.route``: same code path,
same alarms). It also runs, for its aircraft, what needs their state: the link watch and the
periodic steps of silent aircraft (``housekeeping.link_watch``), the rate requests
(``rate_requests``; the frames it would send go to the ingest, which re-packs them with the
monitor's own sequence counter and signing and sends them), and the acknowledgements routed to
it (``PipelineAlarms.acknowledge``).

What it sends back (``WorkerReport``, one per batch that produced anything, over a pipe): the
events with the receive time of the packet behind them, new aircraft, the router's warnings and
what it learnt (ground stations, systems not diagnosed), frames to send, and at the dashboard's
refresh rate a compact ``snapshot.AircraftSnapshot`` per aircraft and its counters.
"""

from __future__ import annotations

import math
import signal
import time
from array import array
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..aircraft import Aircraft
from ..events import Event
from ..profile import MonitorConfig
from ..router import Router
from .housekeeping import link_watch, preload, set_latching
from .rate_requests import RateRequester
from .snapshot import AircraftSnapshot, snapshot

HOUSEKEEPING_S = 0.25  # as the in-process monitor's housekeeping
COUNTS_S = 0.05  # the message counters go back at most this often when nothing else does
FRAMES, ACK, STOP = "frames", "ack", "stop"


@dataclass
class WorkerSpec:
    index: int
    n: int
    config: MonitorConfig
    t0: float  # the monitor's start (event ``t`` counts from it)
    snapshot_s: float  # how often the aircraft snapshots are sent
    full: bool  # snapshots with signals and pipelines (the dashboard is shown)
    request_rates: bool
    measure: bool  # packet latencies (the load benchmark)
    gcs: list[int] = field(default_factory=list)  # ground stations learnt so far (a restarted worker)
    not_diagnosed: dict[int, str] = field(default_factory=dict)  # systems listed so far, likewise


@dataclass
class WorkerReport:
    index: int
    events: list[tuple[list[Event], float | None]] = field(default_factory=list)
    new: list[AircraftSnapshot] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    gcs: list[int] = field(default_factory=list)
    not_diagnosed: dict[int, str] = field(default_factory=dict)
    sends: list[tuple[int, bytes]] = field(default_factory=list)
    snapshots: list[AircraftSnapshot] | None = None
    processed: int = 0  # messages handled since the last report with counters
    handle_errors: int = 0
    cpu_s: float = math.nan  # the worker's process time so far (with the counters)
    latency: bytes = b""  # (recv_t, seconds to handled) pairs as doubles, with ``measure``
    final: bool = False

    def empty(self) -> bool:
        return not (self.events or self.new or self.warnings or self.gcs or self.not_diagnosed or self.sends
                    or self.snapshots is not None or self.final)


class ShardWorker:
    def __init__(self, spec: WorkerSpec, send: Any) -> None:
        self.spec = spec
        self.send = send
        cfg = spec.config
        self.router = Router(cfg, on_new=self._on_new)
        self.router.gcs.add(cfg.source_system)
        self.router.gcs.update(spec.gcs)
        self.router.not_diagnosed.update(spec.not_diagnosed)
        preload(self.router, cfg)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.t0 = spec.t0
        self.lost: set[int] = set()
        self.created: dict[int, float] = {}
        self.report = WorkerReport(spec.index)
        self._warnings = 0
        self._gcs = set(self.router.gcs)
        self._nd: set[int] = set()
        self._latency = array("d")
        self._sent = -math.inf
        packer = mavlink2.MAVLink(None, srcSystem=cfg.source_system, srcComponent=cfg.source_component)
        self.rates = (RateRequester(packer, cfg.source_system, self._send, self._emit, self.t0)
                      if spec.request_rates else None)

    # ------------------------------------------------------------------ in
    def frames(self, batch: list[tuple[bytes, float]]) -> None:
        """Frames accepted by the ingest: parsed and routed as the in-process monitor does."""
        rep, router, t0 = self.report, self.router, self.t0
        measure = self.spec.measure
        for frame, recv_t in batch:
            try:
                msg = self.parser.decode(bytearray(frame))
                events = router.route(msg, recv_t, recv_t - t0)
            except Exception:  # a decoder bug on one odd message must not stop the monitor
                rep.handle_errors += 1
                continue
            rep.processed += 1
            if events:
                rep.events.append((events, recv_t))
            if self.rates is not None:
                ac = router.aircraft.get(msg.get_srcSystem())
                if ac is not None:
                    self.rates.observe(ac, msg, recv_t)
            if measure:
                self._latency.append(recv_t)
                self._latency.append(time.time() - recv_t)
        self._learnt()

    def acknowledge(self, sysid: int, pipeline: str, fault: str, sensor: str, t_rel: float) -> None:
        """The operator's acknowledgement, routed here: the alarm manager decides what it releases."""
        ac = self.router.aircraft.get(sysid)
        pa = ac.alarms.get(pipeline) if ac is not None else None
        if ac is not None and pa is not None:
            evs = pa.acknowledge(fault, sensor, ac.t, t_rel)
            if evs:
                self.report.events.append((evs, None))

    def housekeeping(self, now: float, behind: bool = False) -> None:
        """``housekeeping.link_watch`` for its aircraft; ``behind``: frames wait in its queue (then
        no aircraft is taken as silent, as the in-process monitor skips one whose queue waits)."""
        link_watch(self.router.aircraft.values(), self.lost, self.created, self.spec.config.link_lost_s, now,
                   now - self.t0, self._emit, lambda sysid: behind)
        if self.rates is not None:
            self.rates.poll(now)

    def _request(self, sysid: int) -> str:
        return self.rates.status(sysid) if self.rates is not None else ""

    def snapshots(self, final: bool = False) -> None:
        rep = self.report
        rep.snapshots = [snapshot(ac, ac.sysid in self.lost, self.spec.index, self.spec.full,
                                  self._request(ac.sysid)) for ac in self.router.aircraft.values()]
        rep.cpu_s = time.process_time()
        rep.latency = self._latency.tobytes()
        rep.final = final
        del self._latency[:]

    # ------------------------------------------------------------------ out
    def flush(self) -> None:
        """Send what the last batch produced; counters alone at most every ``COUNTS_S``."""
        rep = self.report
        now = time.monotonic()
        if rep.empty() and not (rep.processed and now - self._sent >= COUNTS_S):
            return
        self.report = WorkerReport(self.spec.index)
        self._sent = now
        self.send(rep)

    def _emit(self, events: list[Event], recv_t: float | None = None) -> None:
        if events:
            self.report.events.append((events, recv_t))

    def _send(self, sysid: int, data: bytes) -> None:
        self.report.sends.append((sysid, data))

    def _on_new(self, ac: Aircraft) -> None:
        self.created[ac.sysid] = time.time()
        set_latching(ac, self.spec.config)
        self.report.new.append(snapshot(ac, False, self.spec.index, self.spec.full, self._request(ac.sysid)))

    def _learnt(self) -> None:
        r, rep = self.router, self.report
        if len(r.warnings) > self._warnings:
            rep.warnings += r.warnings[self._warnings:]
            self._warnings = len(r.warnings)
        if len(r.gcs) > len(self._gcs):
            rep.gcs += sorted(r.gcs - self._gcs)
            self._gcs |= r.gcs
        if len(r.not_diagnosed) > len(self._nd):
            rep.not_diagnosed.update({s: t for s, t in r.not_diagnosed.items() if s not in self._nd})
            self._nd |= set(r.not_diagnosed)

    # ------------------------------------------------------------------ loop
    def run(self, inq: Any) -> None:
        now = time.time()
        next_hk, next_snap = now + HOUSEKEEPING_S, now
        while True:
            item = inq.recv() if inq.poll(max(0.0, min(next_hk, next_snap) - time.time())) else None
            if item is not None:
                if item[0] == FRAMES:
                    self.frames(item[1])
                elif item[0] == ACK:
                    self.acknowledge(*item[1:])
                elif item[0] == STOP:
                    self.snapshots(final=True)
                    self.flush()
                    return
            now = time.time()
            if now >= next_hk:
                self.housekeeping(now, behind=inq.poll())
                self._learnt()
                next_hk = now + HOUSEKEEPING_S
            if now >= next_snap:
                self.snapshots()
                next_snap = now + self.spec.snapshot_s
            self.flush()


def worker_main(spec: WorkerSpec, inq: Any, conn: Any) -> None:
    """The worker process's entry point (``shard.ShardPool`` starts it): ``inq`` the pipe of
    frames and acknowledgements from the ingest, ``conn`` the pipe of reports back."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the ingest's: it stops the workers
    try:
        ShardWorker(spec, conn.send).run(inq)
    except (BrokenPipeError, EOFError, KeyboardInterrupt):  # the ingest went away: nothing to report to
        pass
    finally:
        conn.close()
