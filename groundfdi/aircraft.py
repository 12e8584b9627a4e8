"""One ``Aircraft`` per MAVLink system id (``router.Router`` creates them).

The aircraft owns its decoder, its ``SignalState``, its pipelines and their
alarm states. ``handle(msg, recv_t, t_rel)`` does, per message:

1. link bookkeeping (count, rate, last heard);
2. drop duplicates (same component, message id, sequence number and payload
   as one of its last ``DUPLICATE_WINDOW`` packets: two radios) and, for
   messages with a boot clock, out-of-order samples (older than the last of
   that message type);
3. time the sample on the aircraft's boot clock (``telemetry.clock``: which field
   is the boot clock; wild timestamps and receive-clock steps are dropped or
   re-based, never a reboot); a confirmed reboot resets the pipelines and
   signals and emits one info event;
4. decode into SI signals; NaN / out-of-range values are counted, not stored;
5. step each pipeline one of whose trigger signals was updated (and the
   periodic ones every ``tick_s``) while its rate gate is on (``rate_gate``:
   its inputs at the rates it needs), and pass its verdicts to its alarm
   manager. A pipeline that throws is reset and reported, never fatal: the
   ``link`` pseudo-pipeline's alarm manager raises and clears its error.
"""

from __future__ import annotations

import math
from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .alarms import PipelineAlarms, alarms_for
from .events import Event, Verdict
from .pipeline import Pipeline, pipeline_class
from .profile import Profile
from .rate_gate import OFF, ON, RateGate, merged_needs
from .signals import SIGNALS, SignalState
from .telemetry.clock import REBOOT
from .telemetry.columns import Columns
from .telemetry.decode import Decoder, preferred_message

#: the pseudo-pipeline whose verdicts are about the link, not the aircraft: link loss, pipeline
#: errors, reboots (through the alarm manager like every other verdict)
LINK_PIPELINE = "link"
LINK_CLEAR_S = 0.0

#: packets per component remembered for duplicate detection (MAVLink's seq wraps after 256)
DUPLICATE_WINDOW = 128
#: weight of a new interval in a message type's running receive interval (``LinkStats.interval``)
RATE_GAIN = 0.1
_RANGES = {n: (s.lo, s.hi) for n, s in SIGNALS.items()}


@dataclass
class LinkStats:
    messages: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    reboots: int = 0
    ignored_component: int = 0
    pipeline_errors: int = 0
    first_heard: float = math.nan
    last_heard: float = math.nan
    count: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    last_seen: dict[str, float] = field(default_factory=dict)
    interval: dict[str, float] = field(default_factory=dict)  # EWMA of the receive interval

    def heard(self, msg_type: str, t: float) -> None:
        """One message (or onboard sample) of ``msg_type`` at ``t``: counted, first/last heard."""
        self.messages += 1
        self.count[msg_type] += 1
        if self.first_heard != self.first_heard:
            self.first_heard = t
        self.last_heard = t

    def rate(self, msg_type: str) -> float:
        dt = self.interval.get(msg_type)
        return 1.0 / dt if dt else 0.0

    def rates(self) -> dict[str, float]:
        return {k: self.rate(k) for k in sorted(self.interval)}


class RecentPackets:
    """The last packets of one component, for duplicate detection: a packet whose key (message
    id, sequence number, payload) is among the last ``DUPLICATE_WINDOW``; for a sender that never
    advances seq, only the previous packet again. (Also the links' check before parsing.)"""

    __slots__ = ("order", "seen", "last", "advancing")

    def __init__(self) -> None:
        self.order: deque[tuple[int, int, bytes]] = deque()
        self.seen: set[tuple[int, int, bytes]] = set()
        self.last: tuple[int, int, bytes] | None = None
        self.advancing = False  # has this sender's seq ever changed?

    def seen_before(self, key: tuple[int, int, bytes]) -> bool:
        return key in self.seen or (not self.advancing and key == self.last)

    def add(self, key: tuple[int, int, bytes]) -> None:
        if self.last is not None and key[1] != self.last[1]:
            self.advancing = True
        self.last = key
        if self.advancing:
            self.seen.add(key)
            self.order.append(key)
            if len(self.order) > DUPLICATE_WINDOW:
                self.seen.discard(self.order.popleft())


class Aircraft:
    def __init__(self, sysid: int, profile: Profile, record_series: bool = False,
                 profile_configured: bool = True) -> None:
        self.sysid = sysid
        self.profile = profile
        self.profile_configured = profile_configured
        self.mav_type: str | None = None  # HEARTBEAT type name, None if none was heard first
        self.decoder = Decoder(profile.telemetry)
        self.sig = SignalState()
        self.link = LinkStats()
        self.record_series = record_series
        self.series: dict[str, dict[str, list[float]]] = {}
        self.pipelines: list[Pipeline] = []
        self.alarms: dict[str, PipelineAlarms] = {}
        self.events: list[Event] = []
        for name in profile.run:
            cls = pipeline_class(name)
            p = cls(profile.pipelines[name], profile)
            self.pipelines.append(p)
            self.alarms[name] = alarms_for(sysid, name, profile.pipelines[name])
            self.series[name] = {"t": [], "t_rel": []}
        self.link_alarms = PipelineAlarms(sysid, LINK_PIPELINE, raise_after_s=0.0, clear_after_s=LINK_CLEAR_S)
        self._errored: set[str] = set()
        self.gates = {p.name: RateGate(merged_needs(p.min_rates_hz, profile.rates.get(p.name, {})))
                      for p in self.pipelines}
        self._by_trigger: dict[str, list[Pipeline]] = defaultdict(list)
        for p in self.pipelines:
            for trig in p.triggers:
                self._by_trigger[trig].append(p)
        self._ticked = [p for p in self.pipelines if getattr(p, "tick_s", 0.0) > 0]
        self._next_tick = -math.inf
        self._recent: dict[int, RecentPackets] = {}
        self._last_t: dict[str, float] = {}
        self._timed_seen = False
        self.t = math.nan  # latest sample time (boot clock)
        self.t_rel = 0.0
        self._component = profile.telemetry.aircraft_component

    # ------------------------------------------------------------------
    def handle(self, msg: Any, recv_t: float, t_rel: float) -> list[Event]:
        link = self.link
        mtype = msg.get_type()
        hdr = msg.get_header()
        if self._component and hdr.srcComponent != self._component:
            link.ignored_component += 1
            return []
        link.heard(mtype, recv_t)
        self.t_rel = t_rel
        # a duplicate is a packet of this component seen among its last DUPLICATE_WINDOW: same id,
        # sequence number and payload (the same aircraft heard over two radios). A sender that
        # never advances seq gets the old rule: only the previous packet again is a duplicate.
        key = (hdr.msgId, hdr.seq, bytes(msg.get_payload()))
        recent = self._recent.get(hdr.srcComponent)
        if recent is None:
            recent = self._recent[hdr.srcComponent] = RecentPackets()
        if recent.seen_before(key):
            link.duplicates += 1
            return []
        recent.add(key)
        prev = link.last_seen.get(mtype)
        if prev is not None:
            dt = recv_t - prev
            if dt > 0:
                iv = link.interval.get(mtype)
                link.interval[mtype] = dt if iv is None else iv + RATE_GAIN * (dt - iv)
        link.last_seen[mtype] = recv_t

        handler = self.decoder.handlers.get(mtype)
        if handler is None:
            return []
        events: list[Event] = []
        t, timed, verdict = self.decoder.sample_time(msg, recv_t)
        if t is None:  # the clock disagrees with this sample (telemetry.clock): dropped, counted
            return events
        if timed:
            if verdict == REBOOT:
                events.extend(self._reboot(t, t_rel))
            elif not self._timed_seen:
                # first boot-clock sample: the time base moves from receive time to boot time
                self._timed_seen = True
                self._reset_state()
            last = self._last_t.get(mtype)
            if last is not None and t <= last:
                if t < last:
                    link.out_of_order += 1
                else:
                    link.duplicates += 1
                return events
            self._last_t[mtype] = t
        self.t = t
        updated = handler(msg, t)
        if not updated:
            return events
        return self._apply(mtype, t, updated, t_rel, events)

    def handle_samples(self, source: str, t: float, updated: list[tuple[str, float]], t_rel: float) -> list[Event]:
        """Samples already in SI on the boot clock (an onboard log: ``telemetry.onboard``), from
        ``source`` (its message or topic): counted and rated as a message type, a sample older than
        the source's last is out of order; then stored and stepped as ``handle`` does."""
        link = self.link
        link.heard(source, t)
        self.t_rel = t_rel
        last = self._last_t.get(source)
        if last is not None:
            if t <= last:
                link.out_of_order += 1
                return []
            iv = link.interval.get(source)
            link.interval[source] = t - last if iv is None else iv + RATE_GAIN * (t - last - iv)
        self._last_t[source] = t
        self.t = t
        return self._apply(source, t, updated, t_rel, [])

    def handle_columns(self, cols: Columns, t0: float, sink: Callable[[list[Event]], None] | None = None,
                       progress: Callable[[int], None] | None = None) -> int:
        """An onboard log read whole (``telemetry.columns.Columns``): the same events as
        ``handle_samples`` on each of its samples, but only the samples a pipeline consumes are
        stored and stepped (``column_feed``); the link counters come from the whole columns.
        ``sink`` gets each step's events as they come. Returns how many samples were fed."""
        from .column_feed import feed

        return feed(self, cols, t0, sink, progress)

    def _apply(self, mtype: str, t: float, updated: list[tuple[str, float]], t_rel: float,
               events: list[Event]) -> list[Event]:
        """Store the decoded values (range-checked) and step the pipelines they trigger."""
        sig = self.sig
        store, rejected = sig.store, sig.rejected
        fired: list[Pipeline] = []
        for name, v in updated:
            lo, hi = _RANGES[name]
            if lo <= v <= hi:
                store(name, v, t, mtype)
                ps = self._by_trigger.get(name)
                if ps:
                    for p in ps:
                        if p not in fired:
                            fired.append(p)
            else:
                rejected[name] = rejected.get(name, 0) + 1
        if self._ticked and (t >= self._next_tick or t < self._next_tick - 2.0):
            # (a tick far ahead of the samples came from a receive-clock step: start again)
            self._next_tick = t + 1.0
            for p in self._ticked:
                if p not in fired:
                    fired.append(p)
        for p in fired:
            events.extend(self._step(p, t, t_rel))
        return events

    def needed_message_rates(self) -> dict[str, float]:
        """Message type -> Hz its pipelines need (the rate gates' needs, through the profile's
        telemetry map): what ``--request-rates`` asks the autopilot for."""
        out: dict[str, float] = {}
        for gate in self.gates.values():
            for sig, hz in gate.needs.items():
                msg = preferred_message(self.profile.telemetry, sig)
                if msg is not None:
                    out[msg] = max(out.get(msg, 0.0), hz)
        return out

    def design_rates(self) -> dict[str, float]:
        """Signal -> the highest rate one of its pipelines was designed for (``Pipeline.design_rates_hz``)."""
        out: dict[str, float] = {}
        for p in self.pipelines:
            for k, hz in p.design_rates_hz.items():
                out[k] = max(out.get(k, 0.0), hz)
        return out

    def diagnosis_off(self) -> dict[str, str]:
        """Pipeline -> why it is off (input rates below its needs); empty when all run."""
        return {n: g.reason for n, g in self.gates.items() if g.state == OFF}

    def tick(self, recv_t: float, t_rel: float) -> list[Event]:
        """Step the periodic pipelines with no message (a silent link)."""
        t = self.decoder.clock.now(recv_t)
        if t is None or not self._ticked:
            return []
        if t < self._next_tick:
            return []
        self._next_tick = t + 1.0
        out: list[Event] = []
        for p in self._ticked:
            out.extend(self._step(p, t, t_rel))
        return out

    def _step(self, p: Pipeline, t: float, t_rel: float) -> list[Event]:
        gate = self.gates[p.name]
        if gate.update(self.sig) or gate.state != ON:
            return self._gate_changed(p, gate, t, t_rel)
        try:
            verdicts = p.step(t, self.sig)
        except Exception as e:  # a bug in one pipeline must not take the monitor down
            self.link.pipeline_errors += 1
            p.reset()
            self.alarms[p.name].stale_raised = False
            self._errored.add(p.name)
            return self.link_verdicts([Verdict(
                "pipeline_error", p.name, True, "warning",
                f"{p.name}: internal error {type(e).__name__}: {e}"[:200])], t, t_rel)
        evs = []
        if p.name in self._errored:  # a clean step after an error: the error alarm may clear
            evs = self.link_verdicts([Verdict("pipeline_error", p.name, False, "warning")], t, t_rel)
            if not self.link_alarms.states[f"pipeline_error/{p.name}"].raised:
                self._errored.discard(p.name)
        if self.record_series:
            self._record(p, t, t_rel)
        more = self.alarms[p.name].update(verdicts, p.stale, p.stale_reason, t, t_rel)
        if more:
            self.events.extend(more)
            evs.extend(more)
        return evs

    def link_verdicts(self, verdicts: list[Verdict], t: float, t_rel: float) -> list[Event]:
        """Verdicts of the ``link`` pseudo-pipeline (pipeline errors here, link loss from the live
        monitor's watch) through its alarm manager: raised at once, cleared after its clear time."""
        evs = self.link_alarms.update(verdicts, False, "", t, t_rel)
        self.events.extend(evs)
        return evs

    def _gate_changed(self, p: Pipeline, gate: RateGate, t: float, t_rel: float) -> list[Event]:
        """The rate gate turned the pipeline on or off (or keeps it off): the alarm manager says so."""
        if gate.state == ON:
            p.reset()  # its state came from before the rates fell
        evs = self.alarms[p.name].diagnosis_off(gate.state == OFF, gate.reason, t, t_rel)
        self.events.extend(evs)
        if gate.state == ON:
            return evs + self._step(p, t, t_rel)
        return evs

    def _record(self, p: Pipeline, t: float, t_rel: float) -> None:
        rec = self.series[p.name]
        ts = rec["t"]
        n = len(ts)
        ts.append(t)
        rec["t_rel"].append(t_rel)
        for k, v in p.series.items():
            col = rec.get(k)
            if col is None:
                col = rec[k] = [math.nan] * n
            elif len(col) < n:
                col.extend([math.nan] * (n - len(col)))
            col.append(float(v))

    def series_arrays(self) -> dict[str, dict[str, Any]]:
        """Recorded series as numpy arrays of equal length per pipeline."""
        import numpy as np

        out: dict[str, dict[str, Any]] = {}
        for name, rec in self.series.items():
            n = len(rec["t"])
            out[name] = {k: np.asarray(v + [math.nan] * (n - len(v)), dtype=float) for k, v in rec.items()}
        return out

    def _reset_state(self) -> None:
        self.sig.clear()
        self._last_t.clear()
        for p in self.pipelines:
            p.reset()
        self._next_tick = -math.inf

    def _reboot(self, t: float, t_rel: float) -> list[Event]:
        self.link.reboots += 1
        self.decoder.reset_sources()
        self._reset_state()
        ev = self.link_alarms.notice("vehicle_reboot", "", "info",
                                     f"sys{self.sysid} rebooted: boot clock went back; pipelines restarted",
                                     t, t_rel)
        self.events.append(ev)
        return [ev]

    # ------------------------------------------------------------------
    def active_alarms(self) -> list[tuple[str, str, Any]]:
        out = []
        for name, al in self.alarms.items():
            for fault, st in al.active():
                out.append((name, fault, st))
        return out
