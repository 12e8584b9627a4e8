"""What the monitor does for its aircraft between packets, written once for the in-process
monitor (``daemon.Monitor``) and a worker process of the sharded one (``worker``): the profiles
loaded before the first packet, latching set on a new aircraft, and the link watch (link loss,
periodic steps of silent aircraft)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from ..aircraft import Aircraft
from ..events import Event, Verdict
from ..profile import MonitorConfig
from ..router import Router


def preload(router: Router, config: MonitorConfig) -> None:
    """Load every configured profile (and the default) now: the first load imports the
    pipelines (seconds), which must not happen while the first packets queue up."""
    names = {e.profile for e in config.aircraft.values()} | {config.default_profile}
    for name in sorted(names):
        router._profile(name)


def set_latching(ac: Aircraft, config: MonitorConfig) -> None:
    """A new aircraft's alarm managers latch critical alarms as the config says (live only)."""
    for pa in ac.alarms.values():
        pa.latch_critical = config.latch_critical


def link_watch(aircraft: Iterable[Aircraft], lost: set[int], created: dict[int, float], link_lost_s: float,
               now: float, t_rel: float, emit: Callable[[list[Event]], Any],
               waiting: Callable[[int], bool] = lambda sysid: False) -> None:
    """Link-loss watch and periodic pipeline steps of silent aircraft: an aircraft silent for
    more than ``link_lost_s`` gets a ``link_lost`` warning (and ``telemetry back`` when it
    returns); ``waiting(sysid)``: messages of it wait in a queue (not silent, only behind)."""
    for ac in list(aircraft):
        heard = ac.link.last_heard
        if heard != heard:
            heard = created.get(ac.sysid, now)
        if waiting(ac.sysid):
            continue
        silent = now - heard
        is_lost = silent > link_lost_s
        if is_lost != (ac.sysid in lost):
            (lost.add if is_lost else lost.discard)(ac.sysid)
            emit(ac.link_verdicts([Verdict(
                "link_lost", "telemetry", is_lost, "warning",
                f"sys{ac.sysid}: no telemetry for {silent:.1f} s (no fault alarm can be raised while "
                "the link is lost)" if is_lost else f"sys{ac.sysid}: telemetry back",
                evidence={"silent_s": round(silent, 2)})], ac.t, t_rel))
        evs = ac.tick(now, t_rel)
        if evs:
            emit(evs)


__all__ = ["link_watch", "preload", "set_latching"]
