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
from ..pipeline import Latest, Pipeline, QuietSteps, due_positions, pipeline_class, register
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


def frozen_references(t: np.ndarray, v: np.ndarray, ok: np.ndarray, flying: np.ndarray,
                      tolerance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``frozen_update`` over a stream from no reference: per sample, the reference (value, since)
    after it and the time frozen (NaN where ``ok`` is False: no value, the reference dropped).

    Each sample restarts from itself where the one before did and it differs from that one by more
    than ``tolerance`` (or is not in flight): on whole arrays; only the stretches where one stays
    within the tolerance of the one before go through ``frozen_update`` sample by sample."""
    n = t.size
    ref_v, ref_t = np.where(ok, v, np.nan), np.where(ok, t, np.nan)
    frozen_for = np.where(ok, 0.0, np.nan)
    prev_ok = np.concatenate(([False], ok[:-1]))
    with np.errstate(invalid="ignore"):
        close = ok & prev_ok & flying & ~(np.abs(np.diff(v, prepend=np.nan)) > tolerance)
    okl, vl, tl, fl = ok.tolist(), v.tolist(), t.tolist(), flying.tolist()
    end = 0
    for c in np.flatnonzero(close).tolist():
        if c < end:
            continue
        ref: Ref | None = (vl[c - 1], tl[c - 1])  # (the sample before restarted from itself)
        m = c
        while m < n and okl[m]:
            new, f = frozen_update(ref, vl[m], tl[m], fl[m], tolerance)
            ref_v[m], ref_t[m], frozen_for[m] = new[0], new[1], f
            restarted, ref = new is not ref, new
            m += 1
            if restarted and not (m < n and close[m]):
                break
        end = m
    return ref_v, ref_t, frozen_for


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
        signal's first verdict, its active verdicts and, after each run of them, every step until the
        alarm manager can have cleared the alarm (``clear_after_s`` of inactive verdicts). The other
        steps say "not frozen" to an alarm that is not raised and pending nothing; the frozen
        references they leave (``frozen_references``) are resumed before the next needed step."""
        p: HealthParams = self.params
        n = int(t.size)
        if self._t0 is not None or self._frozen_ref or alarms.states or not n:
            return None
        needed = np.zeros(n, dtype=bool)
        needed[due_positions(t, -math.inf, FULL_CHECK_S, FULL_CHECK_BACK_S)[0]] = True
        needed[0] = True
        gs, gs_t = latest("groundspeed")
        with np.errstate(invalid="ignore"):
            flying = in_flight(t - gs_t, gs, p.missing_after_s, self._flight_speed)
        chains = []
        for name in p.frozen_signals:
            v, tv = latest(name)
            ok = t - tv <= p.missing_after_s  # a verdict (else the reference is dropped)
            ref_v, ref_t, frozen_for = frozen_references(t, v, ok, flying, p.frozen_tolerance)
            verdicts = np.flatnonzero(ok)
            if not verdicts.size:
                continue
            needed[verdicts[0]] = True
            active = frozen_for[verdicts] >= p.frozen_after_s
            needed[verdicts[active]] = True
            # after each run of active verdicts: every step until the clear hysteresis has run out
            for q in np.flatnonzero(active[:-1] & ~active[1:]).tolist():
                first = verdicts[q + 1]
                late = np.flatnonzero(t[verdicts[q + 1:]] - t[first] >= alarms.clear_after_s)
                needed[first:verdicts[q + 1 + late[0]] + 1 if late.size else n] = True
            shown = np.maximum.accumulate(np.where(ok, np.arange(n), -1))  # the step whose frozen_for shows
            chains.append((name, self._frozen_names[name][1], ref_v, ref_t, frozen_for, shown))
        # the state after each last skipped step before a needed one (and after the last step)
        ks = np.flatnonzero(np.concatenate((~needed[:-1] & needed[1:], [not needed[-1]])))
        frozen: list[dict[str, Ref]] = [{} for _ in range(ks.size)]
        series = [{"in_flight": f} for f in np.where(flying[ks], 1.0, 0.0).tolist()]
        for name, key, rv, rt, ff, sh in chains:
            for d, a, b in zip(frozen, rv[ks].tolist(), rt[ks].tolist(), strict=True):
                if a == a:
                    d[name] = (a, b)
            for d, i in zip(series, sh[ks].tolist(), strict=True):
                if i >= 0:
                    d[key] = float(ff[i])
        return QuietSteps(needed, dict(zip((ks + 1).tolist(), zip(frozen, series, strict=True), strict=True)))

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
