"""What the ingest process of a sharded monitor (``monitor --workers N``) knows of an aircraft a
worker process owns: a compact copy of what the dashboard reads (``views.AircraftView``), sent by
the worker at the dashboard's refresh rate, not per packet. ``AircraftSnapshot`` answers the
same attributes as ``aircraft.Aircraft`` for the view (profile name, link counters and rates,
signals, each pipeline's statistics, thresholds, estimator state and estimates, rate gates), so
the dashboard draws a sharded monitor with the same code as an in-process one."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..aircraft import Aircraft, LinkStats
from ..rate_gate import OFF


@dataclass
class ProfileName:
    name: str


@dataclass
class GateSnapshot:
    state: str
    reason: str


@dataclass
class SignalsSnapshot:
    value: dict[str, float] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)


@dataclass
class PipelineSnapshot:
    """One pipeline as ``views.AircraftView`` reads it: its current series, thresholds, staleness,
    estimator state (``state_text``) and estimates (``display``), computed in the worker."""

    name: str
    series: dict[str, float]
    thresholds: dict[str, str]
    stale: bool
    stale_reason: str
    state: str
    shown: list[tuple[str, float | None, str]]

    def state_text(self) -> str:
        return self.state

    def display(self, sig: Any) -> list[tuple[str, float | None, str]]:
        return self.shown


@dataclass
class AircraftSnapshot:
    sysid: int
    profile: ProfileName
    profile_configured: bool
    mav_type: str | None
    t: float
    link: LinkStats
    sig: SignalsSnapshot
    pipelines: list[PipelineSnapshot]
    gates: dict[str, GateSnapshot]
    lost: bool = False
    worker: int = 0  # the worker process that owns it
    request: str = ""  # the worker's rate request for it (``RateRequester.status``)

    def diagnosis_off(self) -> dict[str, str]:
        return {n: g.reason for n, g in self.gates.items() if g.state == OFF}

    def stop_diagnosis(self, why: str) -> None:
        """Its worker died: shown stale until the restarted worker hears it again."""
        for p in self.pipelines:
            p.stale, p.stale_reason = True, why


def snapshot(ac: Aircraft, lost: bool, worker: int, full: bool = True, request: str = "") -> AircraftSnapshot:
    """``ac`` as the dashboard needs it; ``full=False`` (headless) leaves out the signals and the
    pipelines' state, which only the dashboard reads; ``request``: its rate request's status."""
    lk = ac.link
    link = LinkStats(lk.messages, lk.duplicates, lk.out_of_order, lk.reboots, lk.ignored_component,
                     lk.pipeline_errors, lk.first_heard, lk.last_heard, count=dict(lk.count),
                     interval=dict(lk.interval))
    pipes: list[PipelineSnapshot] = []
    sig = SignalsSnapshot()
    if full:
        sig = SignalsSnapshot(dict(ac.sig.value), dict(ac.sig.rejected))
        pipes = [PipelineSnapshot(p.name, {k: _plain(v) for k, v in p.series.items()}, dict(p.thresholds),
                                  p.stale, p.stale_reason, p.state_text(),
                                  [(lab, None if x is None else float(x), unit) for lab, x, unit in p.display(ac.sig)])
                 for p in ac.pipelines]
    return AircraftSnapshot(ac.sysid, ProfileName(ac.profile.name), ac.profile_configured, ac.mav_type,
                            ac.t if ac.t == ac.t else math.nan, link, sig, pipes,
                            {n: GateSnapshot(g.state, g.reason) for n, g in ac.gates.items()}, lost, worker, request)


def _plain(v: Any) -> Any:
    """A series value as a plain float (numpy scalars pickle larger and slower); others as they are."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return v


@dataclass
class _Aircraft:
    aircraft: dict[int, AircraftSnapshot]


@dataclass
class MonitorView:
    """What the dashboard reads of a sharded monitor, copied in the loop (the board, the aircraft's
    snapshots, the warnings, the link-lost set), so a thread can draw it while the loop goes on
    forwarding packets; the snapshots themselves are never changed once received."""

    config: Any
    clock: Any
    t0: float
    links: list[Any]
    warnings: list[str]
    lost: set[int]
    board: Any
    router: _Aircraft
    rates: Any = None  # sharded, each snapshot carries its aircraft's rate request (``request``)

    @classmethod
    def of(cls, mon: Any) -> MonitorView:
        return cls(mon.config, mon.clock, mon.t0, list(mon.links), list(mon.warnings[-1:]), set(mon.lost),
                   mon.board.copy(), _Aircraft(dict(mon.router.aircraft)))
