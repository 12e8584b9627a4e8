"""The ``health`` pipeline, run by every profile: are the inputs there and alive?

Three checks, each owning its own state:

- **missing**: a required signal (the union of every running pipeline's
  ``required`` and this pipeline's own list) not updated for
  ``missing_after_s``: an ``info`` verdict ``signal_missing`` (missing data is
  never a fault alarm);
- **frozen**: in flight only (ground speed above the airframe's flight speed),
  a signal that has not changed by more than ``frozen_tolerance`` for
  ``frozen_after_s``, as a blocked pitot does: a ``critical`` verdict with the
  sensor's fault name (``airspeed_sensor`` for the pitot). On the ground a
  low-resolution sensor sitting at one value is normal and not flagged;
- **out of range**: the decoder rejected (NaN / implausible) at least
  ``out_of_range_count`` values of a signal within ``out_of_range_window_s``:
  a ``warning`` verdict ``signal_out_of_range``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..alarms import AlarmPolicy, PipelineAlarms
from ..events import Verdict
from ..pipeline import Latest, Pipeline, QuietSteps, pipeline_class, register
from ..schema import param
from ..signals import SignalState

FROZEN_FAULT = {"airspeed": "airspeed_sensor", "aoa": "aoa_sensor", "ssa": "sideslip_sensor"}
#: the missing and out-of-range checks run once this long after the last; one this far behind restarts
FULL_CHECK_S = 1.0
FULL_CHECK_BACK_S = 2.0
Ref = tuple[float, float]  # (value, since)


def full_check_due(t: float, due: float) -> bool:
    """Whether the once-a-second checks run at ``t`` (due at ``due``; far ahead of it: a clock step)."""
    return t >= due or t < due - FULL_CHECK_BACK_S


def in_flight(gs_age: Any, gs: Any, missing_after_s: float, flight_speed: float) -> Any:
    """A fresh ground speed above the flight speed (floats or arrays; a NaN speed is not in flight)."""
    return (gs_age < missing_after_s) & (gs > flight_speed)


def frozen_update(ref: Ref | None, v: float, t: float, flying: bool, tolerance: float) -> tuple[Ref, float]:
    """One sample of a frozen check: the reference (value, since) after it and how long the signal
    has stayed within ``tolerance`` of it; a change, or not flying, starts again from the sample."""
    if ref is None or abs(v - ref[0]) > tolerance or not flying:
        return (v, t), 0.0
    return ref, t - ref[1]


@dataclass
class HealthParams:
    """Input health checks (every profile)."""

    required: list[str] = param(["roll", "pitch"], doc="signals always required besides the pipelines' own")
    missing_after_s: float = param(2.0, doc="age after which a required signal is missing", units="s", lo=0.1)
    frozen_signals: list[str] = param(["airspeed"], doc="signals checked for freezing in flight")
    frozen_after_s: float = param(
        4.0, doc="unchanged this long in flight = frozen (a 25 Hz noisy pitot never repeats for 4 s)",
        units="s", lo=0.5)
    frozen_tolerance: float = param(1e-4, doc="change below this counts as unchanged", lo=0.0)
    out_of_range_count: int = param(3, doc="rejected values within the window that raise the warning", lo=1)
    out_of_range_window_s: float = param(10.0, doc="window of the out-of-range count", units="s", lo=0.1)
    alarm: AlarmPolicy = param(AlarmPolicy(raise_s=0.0, clear_s=3.0), doc="alarm policy")


@register
class HealthPipeline(Pipeline):
    name = "health"
    triggers = ("airspeed", "aoa", "ssa")
    params_type = HealthParams
    tick_s = 1.0
    thresholds = {"frozen_airspeed_s": "frozen_after_s"}
    series_units = {"frozen_airspeed_s": "s"}

    def __init__(self, params: HealthParams, profile: Any) -> None:
        super().__init__(params, profile)
        req: list[str] = list(params.required)
        for name in profile.run:
            if name == self.name:
                continue
            cls = pipeline_class(name)
            req.extend(getattr(cls, "required_signals", ()))
        self._required = tuple(dict.fromkeys(req))
        self._flight_speed = profile.airframe.in_flight_speed
        self._frozen_names = {n: (FROZEN_FAULT.get(n, f"{n}_frozen"), f"frozen_{n}_s") for n in params.frozen_signals}
        self._frozen_ref: dict[str, tuple[float, float]] = {}  # signal -> (value, since)
        self._rej_hist: dict[str, deque[tuple[float, int]]] = {}
        self._rej_last: dict[str, int] = {}
        self._t0: float | None = None
        self._next_full = -math.inf

    @property
    def required(self) -> tuple[str, ...]:
        return self._required

    @property
    def reads(self) -> tuple[str, ...]:
        """The required signals (missing), the frozen ones and the ground speed (in flight)."""
        return (*self._required, *self.params.frozen_signals, "groundspeed")

    def step(self, t: float, sig: SignalState) -> list[Verdict]:
        p: HealthParams = self.params
        out: list[Verdict] = []
        if self._t0 is None:
            self._t0 = t
        if full_check_due(t, self._next_full):
            self._next_full = t + FULL_CHECK_S
            self._missing(t, sig, out)
            self._out_of_range(t, sig, out)
        # frozen, in flight only
        flying = bool(in_flight(sig.age("groundspeed", t), sig.value.get("groundspeed", math.nan),
                                p.missing_after_s, self._flight_speed))
        self.series["in_flight"] = 1.0 if flying else 0.0
        for name in p.frozen_signals:
            v = sig.value.get(name)
            if v is None or sig.age(name, t) > p.missing_after_s:
                self._frozen_ref.pop(name, None)
                continue
            self._frozen_ref[name], frozen_for = frozen_update(self._frozen_ref.get(name), v, t, flying,
                                                               p.frozen_tolerance)
            fault, key = self._frozen_names[name]
            self.series[key] = frozen_for
            frozen = frozen_for >= p.frozen_after_s
            # (the words only where an alarm can say them: a cleared alarm says its raising verdict's)
            out.append(Verdict(
                fault, name, frozen, "critical",
                f"{name} frozen at {v:.2f} for {frozen_for:.0f} s in flight" if frozen else "",
                short=f"{name} FROZEN {v:.1f}" if frozen else "",
                estimate={"kind": "frozen", "value": v}, evidence={"frozen_s": frozen_for}))
        return out

    def quiet_steps(self, t: np.ndarray, latest: Latest, alarms: PipelineAlarms) -> QuietSteps | None:
        """From a fresh start: needed are the first step, the once-a-second checks, each frozen
        signal's first verdict, its active verdicts and, after them, every verdict until the alarm
        manager can have cleared the alarm (``clear_after_s`` of inactive ones). The other steps
        say "not frozen" to an alarm that is not raised and pending nothing: the frozen references
        they leave (``frozen_update`` on ``latest``) are resumed before the next needed step."""
        p: HealthParams = self.params
        n = int(t.size)
        if self._t0 is not None or self._frozen_ref or alarms.states or not n:
            return None
        needed = np.zeros(n, dtype=bool)
        tl = t.tolist()
        due = -math.inf
        for k, x in enumerate(tl):
            if full_check_due(x, due):
                due = x + FULL_CHECK_S
                needed[k] = True
        needed[0] = True
        gs, gs_t = latest("groundspeed")
        with np.errstate(invalid="ignore"):
            flying = in_flight(t - gs_t, gs, p.missing_after_s, self._flight_speed).tolist()
        after, tol, clear = p.frozen_after_s, p.frozen_tolerance, alarms.clear_after_s
        chains = []  # per frozen signal: per step, the reference after it, and its series value after it
        for name in p.frozen_signals:
            v, tv = latest(name)
            fresh = (t - tv <= p.missing_after_s).tolist()
            refs: list[Ref | None] = [None] * n
            shown: list[float | None] = [None] * n
            ref: Ref | None = None
            last: float | None = None
            first, hot, since = True, False, math.nan
            for k, (x, val, ok, fl) in enumerate(zip(tl, v.tolist(), fresh, flying, strict=True)):
                if ok:
                    ref, last = frozen_update(ref, val, x, fl, tol)
                    if last >= after:  # active: raised now or later
                        needed[k], hot, since = True, True, math.nan
                    elif hot or first:  # inactive: the alarm may clear (or its state is created) here
                        needed[k], first = True, False
                        if since != since:
                            since = x
                        elif x - since >= clear:
                            hot = False
                else:
                    ref = None
                refs[k], shown[k] = ref, last
            chains.append((name, self._frozen_names[name][1], refs, shown))
        resume = {}
        for k in [*np.flatnonzero(~needed[:-1] & needed[1:]).tolist(), *([n - 1] if not needed[-1] else [])]:
            frozen = {name: r for name, _, refs, _ in chains if (r := refs[k]) is not None}
            series = {"in_flight": 1.0 if flying[k] else 0.0}
            series.update({key: s for _, key, _, shown in chains if (s := shown[k]) is not None})
            resume[k + 1] = (frozen, series)
        return QuietSteps(needed, resume)

    def resume(self, state: tuple[dict[str, Ref], dict[str, float]]) -> None:
        frozen, series = state
        self._frozen_ref = dict(frozen)
        self.series.update(series)

    def _missing(self, t: float, sig: SignalState, out: list[Verdict]) -> None:
        """A required signal older than missing_after_s (grace of 10 s after start for one
        never heard, so a link coming up is not a burst of alarms)."""
        p: HealthParams = self.params
        missing = 0
        for name in self._required:
            age = sig.age(name, t)
            bad = age > p.missing_after_s and (age < math.inf or t - self._t0 > 10.0)
            missing += bad
            out.append(Verdict("signal_missing", name, bad, "info",
                               f"no {name} for {age:.1f} s" if age < math.inf else f"no {name} yet",
                               short=f"{name} missing"))
        self.series["missing"] = float(missing)

    def _out_of_range(self, t: float, sig: SignalState, out: list[Verdict]) -> None:
        p: HealthParams = self.params
        for name, count in sig.rejected.items():
            new = count - self._rej_last.get(name, 0)
            self._rej_last[name] = count
            hist = self._rej_hist.setdefault(name, deque())
            if new > 0:
                hist.append((t, new))
            while hist and hist[0][0] < t - p.out_of_range_window_s:
                hist.popleft()
            recent = sum(n for _, n in hist)
            out.append(Verdict("signal_out_of_range", name, recent >= p.out_of_range_count, "warning",
                               f"{recent} implausible {name} values in {p.out_of_range_window_s:.0f} s",
                               short=f"{name} BAD DATA", evidence={"rejected_total": count}))
