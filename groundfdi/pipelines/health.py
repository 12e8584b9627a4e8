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

from ..alarms import AlarmPolicy
from ..events import Verdict
from ..pipeline import Pipeline, pipeline_class, register
from ..schema import param
from ..signals import SignalState

FROZEN_FAULT = {"airspeed": "airspeed_sensor", "aoa": "aoa_sensor", "ssa": "sideslip_sensor"}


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
        if t >= self._next_full or t < self._next_full - 2.0:  # (far ahead: a clock step)
            self._next_full = t + 1.0
            self._missing(t, sig, out)
            self._out_of_range(t, sig, out)
        # frozen, in flight only
        gs_age = sig.age("groundspeed", t)
        flying = gs_age < p.missing_after_s and sig.value["groundspeed"] > self._flight_speed
        self.series["in_flight"] = 1.0 if flying else 0.0
        for name in p.frozen_signals:
            v = sig.value.get(name)
            if v is None or sig.age(name, t) > p.missing_after_s:
                self._frozen_ref.pop(name, None)
                continue
            ref = self._frozen_ref.get(name)
            if ref is None or abs(v - ref[0]) > p.frozen_tolerance or not flying:
                self._frozen_ref[name] = (v, t)
                frozen_for = 0.0
            else:
                frozen_for = t - ref[1]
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
