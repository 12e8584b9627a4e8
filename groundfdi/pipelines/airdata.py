"""The ``airdata`` pipeline: airspeed, angle-of-attack and sideslip sensor faults (bias, drift,
oscillatory) by the adaptive three-step UKF of Lu et al. (2016) on the kinematic model.

Per IMU sample (trigger ``ax``: HIGHRES_IMU carries the specific force and the gyro rates,
the model inputs u_m of eq. 4) the pipeline runs one ATS-UKF step (``methods.ats_ukf``) with
the measurements y = [V_m (TAS), alpha_m, beta_m, phi_m, theta_m, psi_m] (eq. 5) that are
new since the last step, then per sensor

- FDI: ``F_A,i = C_ii > T_i`` on the windowed innovation covariance (64)-(66);
- OFC: alternating crossings of the weighted estimate f_bar (67) through +/- a in a sliding
  window (``methods.ofc``); detection ``D_i = max(F_A,i, OFC_i)`` (Fig. 4(b));
- characterisation: ``oscillatory`` while OFC, else ``drift`` when a line through the fault
  estimate since detection has a significant slope that explains a good part of it, else
  ``bias``; the magnitude is the amplitude, the current drifted value (with the rate) or the
  mean bias.

Timing: the air-data and attitude messages of one telemetry tick usually arrive after the
tick's IMU message, so the filter step for IMU sample k runs when sample k+1 arrives (one
sample of latency) with the measurements stamped at or after sample k. A measurement not
renewed since it was last used is left out of the update (a 10 Hz yaw is used at 10 Hz).

Staleness: a required signal older than ``stale_after_s`` makes the pipeline stale (no
verdicts, ``stale_reason`` names it); an IMU gap longer than ``max_gap_s`` (the pipeline is not
called during it) restarts the filter. Either way it resumes with a new initial measurement
update, and verdicts are returned only after it.

On the ground (``flying_only``: GPS ground speed below the airframe's ``in_flight_speed``, the
criterion of the ``airspeed`` and ``health`` pipelines) nothing runs: the vanes hang in the wind
and the model's 1/V does not hold on the take-off run; once flying the filter starts with a new
initial measurement update (the start-up alarms of issue 17).

``groundfdi/calibrate/airdata.py`` fits T and eta to fault-free logs (``groundfdi calibrate --pipeline airdata``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..alarms import AlarmPolicy
from ..atmosphere import tas_from_ias
from ..events import Verdict
from ..methods.airdata_model import P_FAULTS, VaneModel
from ..methods.ats_ukf import MODE_INIT, MODE_NAMES, AtsConfig, AtsUkf, UkfTuning
from ..pipeline import Pipeline, register
from ..schema import param
from ..signals import SignalState
from .airdata_track import SensorTrack

LU = "Lu et al. 2016"
SENSORS = ("airspeed", "aoa", "ssa")
FAULTS = ("airspeed_sensor", "aoa_sensor", "sideslip_sensor")
SERIES_SUFFIX = ("V", "alpha", "beta")
STATE_SERIES = ("V", "alpha", "beta", "phi", "theta", "psi")
LABEL = ("AIRSPEED", "AOA", "SSA")
OUTPUTS = ("airspeed", "aoa", "ssa", "roll", "pitch", "yaw")
IMU = ("ax", "ay", "az", "gyro_x", "gyro_y", "gyro_z")
START_GRACE_S = 5.0  # s, a required signal never heard is not "stale" this long after the start


def _three(name: str, v: list[float]) -> None:
    if len(v) != 3:
        raise ValueError(f"{name}: 3 values [V, alpha, beta], got {len(v)}")


@dataclass
class AirdataParams:
    """ATS-UKF air-data fault diagnosis (Lu et al. 2016)."""

    alpha0: float = param(0.8, doc="sigma-point spread alpha_0 of (31)", lo=1e-3, hi=1.0, source=LU + " III A")
    beta0: float = param(2.0, doc="sigma-point prior-distribution factor beta_0 of (31)", lo=0.0,
                         source=LU + " III A")
    kappa: float = param(0.0, doc="secondary sigma-point scaling kappa of (31)", source=LU + " III A")
    sigma_accel: float = param(1e-3, doc="IMU specific-force noise sigma_wx,y,z", units="m/s^2", lo=0.0,
                               source=LU + " after (50)")
    sigma_gyro: float = param(1.8e-5, doc="IMU rate noise sigma_wp,q,r", units="rad/s", lo=0.0,
                              source=LU + " after (50)")
    sigma_airspeed: float = param(0.1, doc="airspeed noise sigma_vV", units="m/s", lo=1e-6,
                                  source=LU + " after (50)")
    sigma_vane: float = param(0.0018, doc="AoA / sideslip vane noise", units="rad", lo=1e-9,
                              source=LU + " after (50)")
    sigma_attitude: float = param(0.0018, doc="Euler-angle noise", units="rad", lo=1e-9,
                                  source=LU + " after (50)")
    q_air: list[float] = param([0.0, 0.0, 0.0], doc="extra random-walk noise density on V, alpha, beta "
                               "for air-mass motion (turbulence) the kinematic model does not see "
                               "[m/s/sqrt(s), rad/sqrt(s), rad/sqrt(s)]; 0 = the paper")
    integrator: str = param("heun", doc="integration of the sigma points over the sample interval (32): "
                            "heun (trapezoid) or rk4", choices=("heun", "rk4"))
    init_state: list[float] = param([], doc="initial state [V, alpha, beta, phi, theta, psi]; "
                                    "empty = the first measurements")
    p0: list[float] = param([1e4, 1e-2, 1e-2, 1e-2, 1e-2, 1e-2], doc="initial covariance diagonal P_0")
    window: int = param(10, doc="innovation-covariance window N of (66)", units="samples", lo=2)
    eta: list[float] = param([5e-3, 2e-5, 2e-5], doc="stop of the initial update: |Delta C_ii| < eta_i (65)",
                             source=LU + " III D")
    threshold: list[float] = param([0.2, 1e-4, 5e-5], doc="FDI thresholds T_i on C_ii [m^2/s^2, rad^2, rad^2]",
                                   source=LU + " III D")
    variant: str = param("ats", doc="ats = ATS-UKF; rts, ukf = the paper's comparison filters (no FDI)",
                         choices=("ats", "rts", "ukf"))
    fault_columns: str = param("flagged", doc="faults the three-step update estimates: the flagged "
                               "sensors, or all three", choices=("flagged", "all"))
    rewind_s: float = param(5.0, doc="at a new detection, undo the state corrections the sensor's "
                            "innovations made in the last rewind_s (the fault leaking in before it "
                            "was detected); 0 = the paper", units="s", lo=0.0)
    hold_z: float = param(3.0, doc="a flagged sensor stays flagged while the window mean of its fault "
                          "estimate f_hat exceeds hold_z times its standard deviation sqrt(P^f) (a "
                          "standing fault is not reported cleared); 0 = the paper (C_ii > T_i alone)",
                          lo=0.0)
    measurement_model: str = param("simple", doc="simple = (19)-(24); vane = real-life boom model "
                                   "(68)-(70)", choices=("simple", "vane"))
    c_alpha0: float = param(0.0, doc="alpha vane offset C_alpha0 (69)", units="rad")
    c_up: float = param(0.0, doc="up-wash factor C_up (69)")
    x_alpha: float = param(0.0, doc="alpha vane position term x_alpha of (69) (paper's sign)", units="m")
    c_beta0: float = param(0.0, doc="beta vane offset C_beta0 (70)", units="rad")
    c_si: float = param(0.0, doc="side-wash factor C_si (70)")
    x_beta: float = param(0.0, doc="beta vane position term x_beta of (70) (paper's sign)", units="m")
    z_beta: float = param(0.0, doc="beta vane position term z_beta of (70)", units="m")
    y_alpha: float = param(0.0, doc="alpha vane lateral position term (minus the vane's y; a right "
                           "wing-tip boom is negative): the vane sees alpha - y_alpha p / V; 0 = the "
                           "paper's nose boom", units="m")
    ofc_threshold: list[float] = param([0.5, 0.0087, 0.0087], doc="OFC thresholds +/- a on f_bar "
                                       "[m/s, rad, rad]")
    ofc_window_s: float = param(3.0, doc="OFC sliding window", units="s", lo=0.1)
    ofc_excursions: int = param(3, doc="alternating threshold excursions in the window that make one "
                                "full oscillation", lo=2)
    ofc_hold_s: float = param(0.5, doc="OFC stays on this long after the last excursion", units="s", lo=0.0)
    drift_t: float = param(4.0, doc="slope t-statistic above which a fault is a drift", lo=0.0)
    drift_fraction: float = param(0.25, doc="and the slope explains at least this fraction of the fault",
                                  lo=0.0)
    drift_min_span_s: float = param(0.5, doc="fault-estimate span needed before a kind is called",
                                    units="s", lo=0.0)
    fit_ratio: float = param(1.5, doc="a line fits the fault estimate when its residual variance is "
                             "at most this times the fault-free innovation variance", lo=1.0)
    classify_max_s: float = param(3.0, doc="a detection becomes an active verdict at the latest this "
                                  "long after its start, kind known or not", units="s", lo=0.0)
    flying_only: bool = param(True, doc="diagnose only while the GPS ground speed exceeds the airframe's "
                              "in_flight_speed (0.8 x stall_speed unless set; ground speed is a signal no "
                              "air-data fault touches): on the ground and the take-off run the vanes hang "
                              "in the wind and the model's 1/V does not hold; the filter starts again, "
                              "with a new initial update, once flying")
    stale_after_s: float = param(0.5, doc="a measurement older than this makes the pipeline stale",
                                 units="s", lo=0.01)
    max_gap_s: float = param(0.5, doc="IMU gap after which the filter restarts", units="s", lo=0.01)
    meas_max_lag_s: float = param(0.05, doc="measurements older than this before the filter epoch are "
                                  "not used in its update", units="s", lo=0.0)
    alarm: AlarmPolicy = param(AlarmPolicy(raise_s=0.0, clear_s=2.0),
                               doc="alarm policy (no raise delay: the verdict itself waits until the kind is known)")

    def validate(self) -> None:
        for name in ("q_air", "eta", "threshold", "ofc_threshold"):
            _three(name, getattr(self, name))
        if self.init_state and len(self.init_state) != 6:
            raise ValueError(f"init_state: 6 values or none, got {len(self.init_state)}")
        if len(self.p0) != 6 or min(self.p0) <= 0:
            raise ValueError("p0: 6 positive values")
        if min(self.threshold) <= 0 or min(self.eta) <= 0 or min(self.ofc_threshold) <= 0:
            raise ValueError("threshold, eta and ofc_threshold must be positive")
        if min(self.q_air) < 0:
            raise ValueError("q_air must be >= 0")

    # --- builders ---------------------------------------------------------------------
    def tuning(self) -> UkfTuning:
        return UkfTuning(
            sigma_w=(self.sigma_accel,) * 3 + (self.sigma_gyro,) * 3,
            sigma_v=(self.sigma_airspeed, self.sigma_vane, self.sigma_vane) + (self.sigma_attitude,) * 3,
            alpha0=self.alpha0, beta0=self.beta0, kappa=self.kappa,
            q_air=(self.q_air[0], self.q_air[1], self.q_air[2]), integrator=self.integrator)

    def config(self) -> AtsConfig:
        return AtsConfig(window=self.window, eta=(self.eta[0], self.eta[1], self.eta[2]),
                         threshold=(self.threshold[0], self.threshold[1], self.threshold[2]),
                         variant=self.variant, fault_columns=self.fault_columns,
                         rewind_s=self.rewind_s, hold_z=self.hold_z)

    def vane(self) -> VaneModel | None:
        if self.measurement_model != "vane":
            return None
        return VaneModel(self.c_alpha0, self.c_up, self.x_alpha, self.c_beta0, self.c_si, self.x_beta,
                         self.z_beta, self.y_alpha)


def _fmt(i: int, est: dict[str, Any]) -> tuple[str, str]:
    """(message part, short text) of an estimate."""
    kind, mag = est["kind"], est["magnitude"]
    if mag != mag:
        mag = 0.0
    if i == 0:
        val = f"{mag:+.1f}m/s" if kind != "oscillatory" else f"{abs(mag):.1f}m/s"
    else:
        d = math.degrees(mag)
        val = f"{d:+.1f}deg" if kind != "oscillatory" else f"{abs(d):.1f}deg"
    k = {"oscillatory": "osc"}.get(kind, kind)
    return f"{kind} {val}", f"{LABEL[i]} {k} {val}"


@register
class AirdataPipeline(Pipeline):
    """ATS-UKF air-data sensor FDD (see the module docstring)."""

    name = "airdata"
    triggers = ("ax",)
    #: the kinematic model (12)-(17) is integrated between IMU samples; the paper's data are
    #: 10-12 Hz and below that the Euler step errors reach the fault sizes (docs/telemetry.md)
    min_rates_hz = {"ax": 10.0, "airspeed": 10.0, "aoa": 10.0, "ssa": 10.0}
    params_type = AirdataParams
    required_signals = IMU + OUTPUTS
    thresholds = {"C_V": "T_V", "C_alpha": "T_alpha", "C_beta": "T_beta"}
    series_units = {"V": "m/s", "alpha": "rad", "beta": "rad"}

    def __init__(self, params: AirdataParams, profile: Any) -> None:
        super().__init__(params, profile)
        self._ias = getattr(getattr(profile, "telemetry", None), "airspeed_kind", "TAS") == "IAS"
        airframe = getattr(profile, "airframe", None)
        self._flight_speed = airframe.in_flight_speed if params.flying_only and airframe is not None else 0.0
        self._required = self.required_signals + (("rho",) if self._ias else ())
        self._tuning = params.tuning()
        self._config = params.config()
        self._vane = params.vane()
        self.filter: AtsUkf | None = None
        self._pend: tuple[float, np.ndarray] | None = None
        self._t_epoch = math.nan
        self._last_used = dict.fromkeys(OUTPUTS, -math.inf)
        self._tracks = [SensorTrack(i, params) for i in range(P_FAULTS)]
        self._T = tuple(params.threshold)
        self.restarts = 0
        self._t_first = math.nan
        self._ran = False
        self.series = {"mode": float(MODE_INIT)}

    @property
    def required(self) -> tuple[str, ...]:
        return self._required

    @staticmethod
    def check_profile(params: AirdataParams, profile: Any) -> None:
        """Refuse a table that cannot run (lengths, signs; also checked by the schema)."""
        params.validate()

    # ------------------------------------------------------------------------------------
    def _stale_reason(self, t: float, sig: SignalState) -> str:
        """Why the inputs are stale ("" if fresh). A signal never heard counts only once the
        pipeline has run or ``START_GRACE_S`` after its first call (a link coming up)."""
        lim = self.params.stale_after_s
        if self._t_first != self._t_first:
            self._t_first = t
        tm = sig.time
        lo = t - lim
        if all(tm.get(n, -math.inf) >= lo for n in self._required):
            return ""
        for n in self._required:
            age = sig.age(n, t)
            if age > lim:
                if age == math.inf and not self._ran and t - self._t_first < START_GRACE_S:
                    return "waiting"
                return f"no {n} for {age:.1f} s" if age < math.inf else f"no {n} yet"
        return ""

    def _flying(self, sig: SignalState) -> bool:
        """Ground speed above the airframe's in-flight speed (no gate without one or without GPS)."""
        fs = self._flight_speed
        if fs <= 0 or sig.time.get("groundspeed", -math.inf) == -math.inf:
            return True
        return bool(sig.value["groundspeed"] > fs)

    def _restart(self) -> None:
        """Forget the filter; the next samples start a new initial measurement update."""
        self.filter = None
        self._pend = None
        self._t_epoch = math.nan
        self._last_used = dict.fromkeys(OUTPUTS, -math.inf)
        self.series["mode"] = float(MODE_INIT)
        for tr in self._tracks:
            tr.restart()

    def step(self, t: float, sig: SignalState) -> list[Verdict]:
        p: AirdataParams = self.params
        if self._pend is not None and t <= self._pend[0]:
            if t < self._pend[0] - 1.0:  # the clock went back (reboot): start again
                self._restart()
                self.restarts += 1
            else:
                return []  # duplicate or out-of-order IMU sample
        reason = self._stale_reason(t, sig)
        if reason == "waiting":
            return []
        if reason:
            if not self.stale:
                self._restart()
            self.stale, self.stale_reason = True, reason
            return []
        self.stale, self.stale_reason = False, ""
        if not self._flying(sig):
            if self._pend is not None:
                self._restart()
            return []
        if self._pend is not None and t - self._pend[0] > p.max_gap_s:
            self._restart()  # IMU gap: the state cannot be propagated across it
            self.restarts += 1
        v = sig.value
        u = np.array([v["ax"], v["ay"], v["az"], v["gyro_x"], v["gyro_y"], v["gyro_z"]])
        pend, self._pend = self._pend, (t, u)
        if pend is None:
            return []
        return self._epoch(pend[0], pend[1], t, sig)

    def _measurements(self, te: float, sig: SignalState) -> tuple[np.ndarray, np.ndarray]:
        """y (6,) and which outputs are new since their last use and not older than
        ``meas_max_lag_s`` before the epoch ``te``."""
        v, tm, used = sig.value, sig.time, self._last_used
        ys = [v[n] for n in OUTPUTS]
        if self._ias:
            ys[0] = tas_from_ias(ys[0], v["rho"])
        lo = te - self.params.meas_max_lag_s
        av = []
        for n in OUTPUTS:
            ti = tm[n]
            a = ti >= lo and ti > used[n]
            if a:
                used[n] = ti
            av.append(a)
        return np.array(ys), np.array(av)

    def _epoch(self, te: float, u: np.ndarray, t: float, sig: SignalState) -> list[Verdict]:
        p: AirdataParams = self.params
        y, avail = self._measurements(te, sig)
        if self.filter is None:
            if not avail.all():
                return []
            x0 = np.array(p.init_state, float) if p.init_state else y.copy()
            self.filter = AtsUkf(self._tuning, self._config, x0, np.diag(p.p0), self._vane)
            self.filter.u_prev = u
            self._t_epoch = te
            return []
        f = self.filter
        self._ran = True
        dt = te - self._t_epoch
        self._t_epoch = te
        try:
            r = f.step(u, y, dt, avail)
        except np.linalg.LinAlgError:  # covariance no longer positive definite: start again
            self._restart()
            self.restarts += 1
            self.series["restarts"] = float(self.restarts)
            return []
        s = self.series
        s["mode"] = float(r.mode)
        s.update(zip(STATE_SERIES, f.x.tolist(), strict=True))
        C, dC, fh, fb = r.C.tolist(), f.dC.tolist(), r.f_hat.tolist(), r.f_bar.tolist()
        flags = r.flags.tolist()
        for i, suf in enumerate(SERIES_SUFFIX):
            s["C_" + suf] = C[i]
            s["T_" + suf] = self._T[i]
            s["dC_" + suf] = dC[i]
            s["fhat_" + suf] = fh[i]
            s["f_" + suf] = fb[i]
            s["FA_" + suf] = float(flags[i])
        if r.mode == MODE_INIT:
            for suf in SERIES_SUFFIX:
                s["D_" + suf] = 0.0
                s["OFC_" + suf] = 0.0
            return []
        out: list[Verdict] = []
        mode = MODE_NAMES[r.mode]
        for i, tr in enumerate(self._tracks):
            d = tr.update(te, flags[i], fh[i], fb[i], C[i])
            suf = SERIES_SUFFIX[i]
            ofc = tr.ofc.active
            s["D_" + suf] = float(d)
            s["OFC_" + suf] = float(ofc)
            if d and tr.classified:
                est = tr.characterise()[0]
                part, short = _fmt(i, est)
                msg = (f"{SENSORS[i]} sensor fault, {part} (C={C[i]:.3g} > T={self._T[i]:.3g}"
                       + (", oscillation" if ofc else "") + ")")
                out.append(Verdict(FAULTS[i], SENSORS[i], True, "critical", msg, short, est,
                                   {"C": C[i], "T": self._T[i], "ofc": ofc, "mode": mode}))
            else:
                out.append(Verdict(FAULTS[i], SENSORS[i], False, "critical",
                                   evidence={"C": C[i], "T": self._T[i]}))
        return out

    # ---- dashboard (Pipeline.display / state_text)
    def display(self, sig: SignalState) -> list[tuple[str, float | None, str]]:
        s = self.series
        return [("UKF V", s.get("V"), "m/s"), ("UKF alpha", math.degrees(s.get("alpha", math.nan)), "deg"),
                ("UKF beta", math.degrees(s.get("beta", math.nan)), "deg")]

    def state_text(self) -> str:
        m = self.series.get("mode")
        return "" if m is None or m != m else str(MODE_NAMES.get(int(m), m))
