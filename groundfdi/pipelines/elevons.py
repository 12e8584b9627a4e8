"""The ``elevons`` pipeline: stuck left / right elevon on a flying wing, by the MMAE
(method C) of Venkataraman et al., with the parity-space baseline (method A) beside it
(papers/venkataraman-elevon-fdi-comparison.txt; ``methods.mmae``, ``methods.parity``,
``methods.lateral_model``).

Per ATTITUDE sample (trigger ``roll``; p and r come in the same message) the pipeline
takes the latest elevon commands δl, δr (SERVO_OUTPUT_RAW through the profile's PWM maps,
radians) and runs

- method C: the actuator-filtered commands drive the bank of three steady-state Kalman
  filters (nominal (10), left stuck and right stuck (11)); the p, r, φ residuals go
  through fifth-order Bessel filters; RES (13) feeds the posterior evaluator (14), its
  gain g scaled by the residual level now (``level_reference``; ``MMAE._scale_gain``).
  The side rule: p_left + p_right above ``select_probability`` (0.5) means an elevon is
  stuck; ``left_elevon_stuck`` / ``right_elevon_stuck`` (critical) are active only while
  that model is above 0.5 and ``side_ratio`` times the other side's, with the stuck
  filter's estimate of the position (``estimate.position_deg``); in between, the warning
  ``elevon_stuck`` (sensor ``elevons``) "an elevon is stuck, side not yet known";
- method A: the roll-rate residual e_p of the open-loop model, |e_p| ≥ 12.5 °/s; it is
  reported as its own fault ``elevon_parity`` (severity warning, sensor ``elevons``,
  the residual in ``evidence``) so the two methods can be compared on one flight
  without double alarms.

Sample rate. The discretisation and the number of delay states (10) follow the measured
ATTITUDE rate: the first ``rate_samples`` intervals are collected (no verdicts yet) and
their median is the design Δt (92 Hz → 4 delay states, 46 Hz → 2). A running estimate of
the interval is kept; when it moves by more than ``rate_tolerance`` the rate is measured
again and the filters are rebuilt (the model probabilities are kept).

Staleness. Commands older than ``max_command_age_s``, or an ATTITUDE gap longer than
``max_gap_s``, make the pipeline stale (no verdicts). When the inputs return, the
filters restart from the measurements and run ``warmup_s`` without updating the
probabilities or giving verdicts; the probabilities themselves are kept across the gap
(a stuck elevon does not free itself because the link dropped). A clock going backwards
by more than ``max_gap_s`` is a reboot: everything restarts from the priors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..events import Verdict
from ..methods.lateral_model import LateralModel
from ..methods.mmae import MMAE
from ..methods.parity import ParityRollRate
from ..pipeline import Pipeline, register
from ..signals import SignalState
from ..units import DEG2RAD
from .elevons_params import ElevonsParams

INPUTS = ("roll", "p", "r")
COMMANDS = ("elevon_left", "elevon_right")


@dataclass
class _Clock:
    """Sample-interval bookkeeping: the initial median and the running estimate."""

    intervals: list[float] = field(default_factory=list)
    dt: float = 0.0  # design interval (0 = still measuring)
    running: float = 0.0


@register
class ElevonsPipeline(Pipeline):
    name = "elevons"
    triggers = ("roll",)
    #: the MMAE's delay states (10) need dt <= tau_f = 0.05 s, i.e. 20 Hz; the paper flew 92 Hz, the
    #: issue-11 external evaluation 92 and 50 Hz; thinned replay logs still detect at 9 Hz, but
    #: on 12 minutes of calm flight only (benchmarks/rate_effect.py, docs/telemetry.md)
    min_rates_hz = {"roll": 20.0, "elevon_left": 20.0, "elevon_right": 20.0}
    #: the paper's 92 Hz (Sect. 2.1), at which q_plant_std and the gain reference of configs/vireo.toml are set
    design_rates_hz = {"roll": 92.0, "p": 92.0, "r": 92.0, "elevon_left": 92.0, "elevon_right": 92.0}
    params_type = ElevonsParams
    thresholds = {
        "prob_left": "select_probability",
        "prob_right": "select_probability",
        "prob_stuck": "select_probability",
        "res_nominal": "res_gate",
        "res_left": "res_gate",
        "res_right": "res_gate",
        "parity_residual": "parity_threshold",
    }
    series_units = {"stuck_left_deg": "deg", "stuck_right_deg": "deg", "parity_residual": "deg/s"}

    @staticmethod
    def check_profile(params: ElevonsParams, profile: Any) -> None:
        tm = profile.telemetry
        missing = [n for n in COMMANDS if getattr(tm, n, None) is None]
        if missing:
            raise ValueError(f"needs the PWM maps telemetry.{' and telemetry.'.join(missing)}")
        a = np.asarray(params.a_lat, float)
        if not np.all(np.isfinite(a)) or np.any(np.linalg.eigvals(a).real >= 0.0):
            raise ValueError("a_lat must be a stable (Hurwitz) lateral model for method A's "
                             "open-loop prediction")

    def __init__(self, params: ElevonsParams, profile: Any) -> None:
        super().__init__(params, profile)
        self.model = LateralModel.from_aileron(params.a_lat, params.b_lat)
        self.settings = params.settings()
        self.mmae: MMAE | None = None
        self.parity: ParityRollRate | None = None
        self.clock = _Clock()
        self.last_t: float | None = None
        self.warm_until = math.inf
        self.need_init = True
        self.rebuilds = 0
        self.unusable = ""
        self.probabilities = np.array(params.priors, float)
        self.series = {"select_probability": params.select_probability, "res_gate": params.gate,
                       "parity_threshold": params.parity_threshold}

    @property
    def required(self) -> tuple[str, ...]:
        return INPUTS + COMMANDS

    # -- timing -------------------------------------------------------------------------

    def _build(self, dt: float) -> None:
        p = self.params
        level = None
        if self.mmae is not None:
            self.probabilities = self.mmae.probabilities.copy()
            level = self.mmae.level
        self.mmae = MMAE(self.model, dt, self.settings)
        self.mmae.evaluator.p = self.probabilities.copy()
        if level is not None:
            self.mmae.level = level
        self.parity = None
        if p.parity:
            lo, hi = p.position_limits_deg
            self.parity = ParityRollRate(
                np.asarray(p.a_lat, float), np.asarray(p.b_lat, float), dt,
                actuator_zeta=p.actuator_zeta, actuator_omega=p.actuator_omega, delay=p.delay_s,
                position_limits=(lo * DEG2RAD, hi * DEG2RAD), rate_limit=p.rate_limit_deg_s * DEG2RAD,
                bessel_order=p.parity_bessel_order, bessel_cutoff=p.parity_bessel_cutoff,
                threshold=p.parity_threshold, aileron_trim=p.aileron_trim_deg * DEG2RAD)
        self.clock.dt = dt
        self.clock.running = dt
        self.need_init = True

    def _track_rate(self, interval: float) -> None:
        """Collect intervals until the design rate is known; afterwards follow the
        running interval and re-measure when it drifts away."""
        c = self.clock
        if interval <= 0.0 or interval > self.params.max_gap_s:
            return
        if c.dt == 0.0:
            c.intervals.append(interval)
            if len(c.intervals) >= self.params.rate_samples:
                dt = float(np.median(c.intervals))
                c.intervals.clear()
                try:
                    self._build(dt)
                except ValueError as e:  # e.g. a Bessel cutoff above the Nyquist frequency
                    self.unusable = f"ATTITUDE at {1.0 / dt:.1f} Hz is too slow ({e})"
                    self.mmae = None
                    c.dt = 0.0
            return
        c.running += 0.02 * (interval - c.running)
        if abs(c.running / c.dt - 1.0) > self.params.rate_tolerance:
            self.rebuilds += 1
            if self.mmae is not None:
                self.probabilities = self.mmae.probabilities.copy()
            c.dt = 0.0
            c.intervals.clear()

    def _stale(self, reason: str) -> list[Verdict]:
        self.stale = True
        self.stale_reason = reason
        self.need_init = True
        return []

    # -- step ---------------------------------------------------------------------------

    def step(self, t: float, sig: SignalState) -> list[Verdict]:
        p = self.params
        last = self.last_t
        if last is not None and t <= last:
            if t < last - p.max_gap_s:  # clock went backwards: reboot
                self.reset()
                return self.step(t, sig)
            return []  # duplicate or out of order
        self.last_t = t
        gap = math.inf if last is None else t - last
        if last is not None:
            self._track_rate(gap)
        if not sig.fresh(INPUTS, t, p.max_gap_s):
            return self._stale("no ATTITUDE roll / rates")
        if not sig.fresh(COMMANDS, t, p.max_command_age_s):
            return self._stale("elevon commands (SERVO_OUTPUT_RAW) missing or old")
        if gap > p.max_gap_s and last is not None:
            self.need_init = True
        self.stale = False
        self.stale_reason = ""
        if self.unusable:
            return self._stale(self.unusable)
        if self.clock.dt == 0.0 and last is not None and gap > p.max_gap_s:
            return self._stale(f"ATTITUDE at {1.0 / gap:.1f} Hz is too slow (interval above max_gap_s)")
        if self.clock.dt == 0.0 or self.mmae is None:
            return []  # measuring the sample rate
        val = sig.value
        cmd = np.array((val["elevon_left"], val["elevon_right"]))
        roll, rate_p, rate_r = val["roll"], val["p"], val["r"]
        if self.need_init:
            self.mmae.initialise(cmd, rate_p, rate_r, roll)
            if self.parity is not None:
                self.parity.initialise(cmd, rate_p, rate_r, roll)
            self.need_init = False
            self.warm_until = t + p.warmup_s
        warm = t >= self.warm_until
        res = self.mmae.step(cmd, rate_p, rate_r, roll, evaluate=warm)
        e_a = self.parity.step(cmd, rate_p) if self.parity is not None else math.nan
        prob = self.mmae.probabilities
        stuck_l, stuck_r = self.mmae.stuck_position
        s = self.series
        s["prob_nominal"], s["prob_left"], s["prob_right"] = (float(x) for x in prob)
        s["prob_stuck"] = s["prob_left"] + s["prob_right"]
        s["res_level"] = self.mmae.level
        s["gain"] = self.mmae.evaluator.gain
        s["res_nominal"], s["res_left"], s["res_right"] = (float(x) for x in res)
        s["stuck_left_deg"] = stuck_l / DEG2RAD
        s["stuck_right_deg"] = stuck_r / DEG2RAD
        s["parity_residual"] = e_a
        s["delay_states"] = float(self.mmae.n_delay)
        s["rate_hz"] = 1.0 / self.clock.dt
        if not warm:
            return []
        return self._verdicts(prob, res, stuck_l / DEG2RAD, stuck_r / DEG2RAD, e_a)

    def _verdicts(self, prob: np.ndarray, res: np.ndarray, pos_l: float, pos_r: float,
                  e_a: float) -> list[Verdict]:
        """The side rule: p_left + p_right above ``select_probability`` says an elevon is
        stuck; a side is named (critical) only when its own model is selected and at
        least ``side_ratio`` times as probable as the other's; until then the one
        warning ``elevon_stuck`` (sensor ``elevons``) says so, without a side."""
        p = self.params
        sel, ratio = p.select_probability, p.side_ratio
        p_l, p_r = float(prob[1]), float(prob[2])
        evidence = {"p_nominal": float(prob[0]), "p_left": p_l, "p_right": p_r,
                    "res_nominal": float(res[0]), "res_left": float(res[1]),
                    "res_right": float(res[2])}
        sided = {"left": p_l > sel and p_l >= ratio * p_r, "right": p_r > sel and p_r >= ratio * p_l}
        unsided = p_l + p_r > sel and not (sided["left"] or sided["right"])
        out = [Verdict(
            "elevon_stuck", "elevons", unsided, "warning",
            f"an elevon is stuck, side not yet known (MMAE p_left={p_l:.2f}, p_right={p_r:.2f}; a side "
            f"needs p > {sel:.2f} and {ratio:g}x the other)" if unsided else "",
            f"side? L{p_l:.2f} R{p_r:.2f}" if unsided else "",
            {"position_if_left_deg": round(pos_l, 2), "position_if_right_deg": round(pos_r, 2)}
            if unsided else {},
            dict(evidence, probability=p_l + p_r),
        )]
        for side, fault, sensor, p_i, pos in (("left", "left_elevon_stuck", "elevon_left", p_l, pos_l),
                                              ("right", "right_elevon_stuck", "elevon_right", p_r, pos_r)):
            active = sided[side]
            out.append(Verdict(
                fault, sensor, active, "critical",
                f"{side} elevon stuck at {pos:+.1f} deg (MMAE p={p_i:.2f})" if active else "",
                f"at {pos:+.1f}deg p={p_i:.2f}" if active else "",
                {"position_deg": round(pos, 2)} if active else {},
                dict(evidence, probability=p_i),
            ))
        if self.parity is not None:
            active = self.parity.active
            thr = self.params.parity_threshold
            out.append(Verdict(
                "elevon_parity", "elevons", active, "info",
                f"elevon roll-rate residual {e_a:+.1f} deg/s beyond {thr:.1f} (method A)" if active else "",
                f"{e_a:+.0f}dps" if active else "",
                {},
                {"residual_deg_s": float(e_a), "threshold_deg_s": thr,
                 "predicted_p_deg_s": self.parity.predicted_p / DEG2RAD},
            ))
        return out
