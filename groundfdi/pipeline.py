"""The pipeline interface and registry.

A pipeline is pure: it is built from its profile parameters, receives the
aircraft's ``SignalState`` each time one of its trigger signals is updated,
and returns ``Verdict``s. It owns no I/O and reads no clock; time comes in as
``t`` (seconds, the aircraft's boot-clock time base). Replaying the same
input gives the same output.

``series`` holds the pipeline's named time series (residuals, test
statistics, thresholds, estimates) as of the last step, for reports, plots and
the dashboard. ``stale`` is True while its inputs are missing; the alarm
manager then raises an "inputs stale" info event and no fault alarm.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .events import Verdict
from .signals import SignalState

if TYPE_CHECKING:
    from .alarms import PipelineAlarms


def due_positions(t: np.ndarray, due: float, every_s: float, back_s: float) -> tuple[list[int], float]:
    """Of times ``t`` (a stream's samples), the positions at which a periodic task runs: at a sample at
    or after its due time ``due`` (or more than ``back_s`` before it: a clock step), due again
    ``every_s`` later; and the due time after the last."""
    out = []
    if t.size and due - back_s <= t[0] and (t.size < 2 or bool((t[1:] >= t[:-1]).all())):
        # time never goes back: each one is the first sample at or after the due time
        find, n = t.searchsorted, int(t.size)
        i = int(find(due))
        while i < n:
            out.append(i)
            due = float(t[i]) + every_s
            i = int(find(due))
        return out, due
    for i, x in enumerate(t.tolist()):
        if x >= due or x < due - back_s:
            due = x + every_s
            out.append(i)
    return out, due


#: a signal's last valid value and its time at each of some step times (NaN and -inf before its first)
Latest = Callable[[str], tuple[np.ndarray, np.ndarray]]


@dataclass
class QuietSteps:
    """Which of a pipeline's coming steps can change what it reports (``Pipeline.quiet_steps``)."""

    needed: np.ndarray  # per step: must be stepped (the others return nothing the alarm manager acts on)
    #: step index -> the state to ``resume`` before it (the state the skipped steps before it would
    #: have left); index ``len(needed)``: after the last step
    resume: dict[int, Any]


class Pipeline:
    """Base class. Subclasses set ``name``, ``triggers``, ``required`` and
    implement ``step``."""

    name: ClassVar[str] = ""
    #: signals whose update calls ``step`` (usually the method's sample clock)
    triggers: ClassVar[tuple[str, ...]] = ()
    #: describes the parameter table of the profile (a dataclass type)
    params_type: ClassVar[type | None] = None

    def __init__(self, params: Any, profile: Any) -> None:
        self.params = params
        self.profile = profile
        self.series: dict[str, float] = {}
        self.stale: bool = False
        self.stale_reason: str = ""

    #: signals the pipeline needs fresh to run (the health pipeline watches them)
    required_signals: ClassVar[tuple[str, ...]] = ()
    #: > 0: also stepped every ``tick_s`` seconds of aircraft time on any message
    tick_s: ClassVar[float] = 0.0
    #: input rates the method needs (signal -> Hz); below them it is not run (``rate_gate``)
    min_rates_hz: ClassVar[dict[str, float]] = {}
    #: the rates the method was designed and its thresholds calibrated at (signal -> Hz): an onboard
    #: log's faster sources are thinned to them (``telemetry.onboard``, docs/telemetry.md)
    design_rates_hz: ClassVar[dict[str, float]] = {}

    @property
    def required(self) -> tuple[str, ...]:
        return self.required_signals

    @property
    def reads(self) -> tuple[str, ...] | None:
        """The signals whose latest value or time ``step`` reads (``SignalState.value`` / ``time``),
        or None: any. Between two steps an onboard log's samples of other signals need not reach
        the aircraft (``column_feed``); the rejection counts are always kept."""
        return None

    def step(self, t: float, sig: SignalState) -> list[Verdict]:
        raise NotImplementedError

    def quiet_steps(self, t: np.ndarray, latest: Latest, alarms: PipelineAlarms) -> QuietSteps | None:
        """For a log read whole (``column_feed``), with the pipeline and ``alarms`` as they are now:
        of the steps it will take at times ``t``, the ones whose verdicts change no alarm state and
        whose own state the next needed step can ``resume``; ``latest(signal)`` gives what the
        signal table will hold at each. None (the default): every step is needed."""
        return None

    def resume(self, state: Any) -> None:
        """Take the state ``quiet_steps`` worked out for the steps it skipped."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget all state (vehicle reboot); parameters stay."""
        self.__init__(self.params, self.profile)  # type: ignore[misc]

    #: the threshold of a series that decides a verdict: another series ({"glrt_r1": "gamma_r1"}) or a
    #: parameter of ``params_type`` (a constant); a plot draws them together
    thresholds: ClassVar[dict[str, str]] = {}
    #: units of the recorded series, for plots ({"r1": "m/s"}); a series not listed has none
    series_units: ClassVar[dict[str, str]] = {}

    # ---- what the dashboard shows (it renders these without knowing pipeline names)
    def display(self, sig: SignalState) -> list[tuple[str, float | None, str]]:
        """(label, value, unit) rows of the pipeline's estimates, shown beside the measurements."""
        return []

    def state_text(self) -> str:
        """The estimator's state in a few words ("adapting", a mode name), or ""."""
        a = self.series.get("adapting")
        if a is None or a != a:
            return ""
        return "adapting" if a >= 0.5 else "FROZEN"


REGISTRY: dict[str, type[Pipeline]] = {}


def register(cls: type[Pipeline]) -> type[Pipeline]:
    """Class decorator adding a pipeline to the registry under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    REGISTRY[cls.name] = cls
    return cls


def pipeline_class(name: str) -> type[Pipeline]:
    _load_builtin()
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown pipeline {name!r}; known: {sorted(REGISTRY)}") from None


_loaded = False


def _load_builtin() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    import importlib
    import pkgutil

    from . import pipelines

    for mod in pkgutil.iter_modules(pipelines.__path__):
        importlib.import_module(f"{pipelines.__name__}.{mod.name}")
