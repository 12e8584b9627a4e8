"""The alarm manager: the only place an alarm is raised or cleared.

Pipelines return ``Verdict``s (a test's H0/H1 decision per step); for each
(aircraft, pipeline, fault, sensor) the manager keeps one ``AlarmState`` and applies

- raise hysteresis: the verdict must be active for ``raise_after_s`` of the
  aircraft's time before the alarm is raised (0 = at once);
- clear hysteresis: inactive for ``clear_after_s`` before it is cleared;
- latching: a latched alarm clears only when its condition has cleared
  (inactive for ``clear_after_s``) *and* the operator has acknowledged it
  (``acknowledge``), whichever comes last. When the condition clears first,
  one ``condition_cleared`` info event says so and the alarm stays raised;
  if the condition returns before the acknowledgement, the alarm is raised
  again (a new ``raised`` event, unacknowledged).
  The live monitor latches every critical alarm (``MonitorConfig.latch_critical``);
  a profile's ``alarm.latch`` latches all of a pipeline's alarms everywhere
  (in replay, with nobody to acknowledge, they are never cleared);
- staleness: while a pipeline reports stale inputs it raises one
  ``inputs_stale`` info event; pending raises are forgotten and no fault
  alarm can be raised; alarms already raised stay raised (we do not know).
  A pipeline that has never had fresh inputs (a link coming up, one message
  type arriving before the others) raises no ``inputs_stale``: it has not
  started yet, and a signal that never comes is the ``health`` pipeline's
  ``signal_missing``.

The per-pipeline values are one ``AlarmPolicy`` table in the pipeline's
parameters (``[pipelines.NAME] alarm = {raise_s = ..., clear_s = ..., latch = ...}``),
else the defaults below.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from .events import Event, Verdict
from .schema import param

CONDITION_CLEARED = "condition_cleared"  # the info event of a latched alarm whose condition cleared
RAISE_AFTER_S = 0.0
CLEAR_AFTER_S = 5.0


@dataclass
class AlarmPolicy:
    """How the alarm manager turns a pipeline's verdicts into alarms."""

    raise_s: float = param(RAISE_AFTER_S, doc="raise hysteresis: the verdict active this long before the alarm",
                           units="s", lo=0.0)
    clear_s: float = param(CLEAR_AFTER_S, doc="clear hysteresis: the verdict inactive this long before it clears",
                           units="s", lo=0.0)
    latch: bool = param(False, doc="a raised alarm is never cleared by the pipeline (only acknowledged)")


@dataclass
class AlarmState:
    raised: bool = False
    active_since: float = math.nan
    inactive_since: float = math.nan
    last: Verdict | None = None
    acknowledged: bool = False
    condition_cleared: bool = False  # latched: the condition cleared, the acknowledgement awaited


@dataclass
class PipelineAlarms:
    """Alarm states of one pipeline of one aircraft."""

    sysid: int
    pipeline: str
    raise_after_s: float = RAISE_AFTER_S
    clear_after_s: float = CLEAR_AFTER_S
    latch: bool = False
    latch_critical: bool = False  # the live monitor: critical alarms wait for the operator
    states: dict[str, AlarmState] = field(default_factory=dict)
    stale_raised: bool = False
    off_raised: bool = False  # "diagnosis off": inputs below the rates the method needs
    started: bool = False  # has had fresh inputs at least once

    def update(
        self, verdicts: list[Verdict], stale: bool, stale_reason: str, t: float, t_rel: float
    ) -> list[Event]:
        events: list[Event] = []
        if stale:
            if not self.stale_raised and self.started:
                self.stale_raised = True
                events.append(self._event(t, t_rel, "inputs_stale", stale_reason or "inputs", "raised",
                                          "info", f"{self.pipeline}: inputs stale ({stale_reason})"))
            for st in self.states.values():
                st.active_since = math.nan
            return events
        self.started = True
        if self.stale_raised:
            self.stale_raised = False
            events.append(self._event(t, t_rel, "inputs_stale", stale_reason or "inputs", "cleared",
                                      "info", f"{self.pipeline}: inputs fresh again"))
        for v in verdicts:
            key = f"{v.fault}/{v.sensor}"
            st = self.states.get(key)
            if st is None:
                st = self.states[key] = AlarmState()
            if v.active:
                st.inactive_since = math.nan
                if st.active_since != st.active_since:  # NaN: newly active
                    st.active_since = t
                st.last = v
                if st.condition_cleared and t - st.active_since >= self.raise_after_s:
                    st.raised = False  # a latched alarm's condition returned: raised again
                    st.condition_cleared = False
                if not st.raised and t - st.active_since >= self.raise_after_s:
                    st.raised = True
                    st.acknowledged = False
                    events.append(self._from_verdict(v, t, t_rel, "raised"))
            else:
                st.active_since = math.nan
                if st.raised and not st.condition_cleared:
                    if st.inactive_since != st.inactive_since:
                        st.inactive_since = t
                    if t - st.inactive_since >= self.clear_after_s:
                        st.inactive_since = math.nan
                        if self._latched(st) and not st.acknowledged:
                            st.condition_cleared = True
                            events.append(self._condition_cleared(st, v, t, t_rel))
                        else:
                            st.raised = False
                            events.append(self._from_verdict(v, t, t_rel, "cleared", st.last))
        return events

    def acknowledge(self, fault: str, sensor: str, t: float, t_rel: float) -> list[Event]:
        """The operator acknowledged alarm ``fault``/``sensor``: a latched alarm whose condition
        has cleared clears now; one still active clears when its condition does."""
        st = self.states.get(f"{fault}/{sensor}")
        if st is None or not st.raised:
            return []
        st.acknowledged = True
        if not st.condition_cleared:
            return []
        st.raised = False
        st.condition_cleared = False
        assert st.last is not None
        return [self._from_verdict(dataclasses.replace(st.last, active=False, message=""), t, t_rel,
                                   "cleared", st.last)]

    def _latched(self, st: AlarmState) -> bool:
        return self.latch or (self.latch_critical and st.last is not None and st.last.severity == "critical")

    def _condition_cleared(self, st: AlarmState, v: Verdict, t: float, t_rel: float) -> Event:
        src = st.last or v
        return self._event(t, t_rel, CONDITION_CLEARED, src.sensor or v.sensor, "raised", "info",
                           f"{src.fault} condition cleared: acknowledge to clear", alarm=src.fault)

    def notice(self, fault: str, sensor: str, severity: str, message: str, t: float, t_rel: float,
               **evidence: Any) -> Event:
        """A momentary event (a reboot, rates that did not arrive): raised once, nothing to clear."""
        return self._event(t, t_rel, fault, sensor, "raised", severity, message, **evidence)

    def diagnosis_off(self, off: bool, reason: str, t: float, t_rel: float) -> list[Event]:
        """The rate gate's decision (``rate_gate``): one info event when the diagnosis goes off
        (pending raises are forgotten, alarms already raised stay: we do not know) and one when it
        comes back."""
        if off:
            for st in self.states.values():
                st.active_since = math.nan
            if self.off_raised:
                return []
            self.off_raised = True
            return [self._event(t, t_rel, "diagnosis_off", "rates", "raised", "info",
                                f"{self.pipeline} diagnosis off: {reason}")]
        if not self.off_raised:
            return []
        self.off_raised = False
        return [self._event(t, t_rel, "diagnosis_off", "rates", "cleared", "info",
                            f"{self.pipeline} diagnosis on: input rates adequate")]

    def active(self) -> list[tuple[str, AlarmState]]:
        return [(k, s) for k, s in self.states.items() if s.raised]

    def _from_verdict(self, v: Verdict, t: float, t_rel: float, state: str,
                      raised_with: Verdict | None = None) -> Event:
        src = raised_with or v
        msg = v.message or src.message
        if state == "cleared":
            msg = f"cleared: {src.message}" if src.message else "cleared"
        return Event(t_rel, t, self.sysid, self.pipeline, v.fault, v.sensor or src.sensor, state,
                     src.severity, msg, dict(v.estimate if state == "raised" else src.estimate),
                     dict(v.evidence), src.short)

    def _event(self, t: float, t_rel: float, fault: str, sensor: str, state: str, severity: str,
               message: str, **extra: Any) -> Event:
        return Event(t_rel, t, self.sysid, self.pipeline, fault, sensor, state, severity, message,
                     evidence=extra)


def alarms_for(sysid: int, pipeline: str, params: Any) -> PipelineAlarms:
    """The alarm states of one pipeline, with its parameters' ``alarm`` policy (defaults without one)."""
    policy: AlarmPolicy = getattr(params, "alarm", None) or AlarmPolicy()
    return PipelineAlarms(sysid, pipeline, raise_after_s=policy.raise_s, clear_after_s=policy.clear_s,
                          latch=policy.latch)
