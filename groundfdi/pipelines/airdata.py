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
from typing import Any

import numpy as np

from ..atmosphere import tas_from_ias
from ..events import Verdict
from ..methods.airdata_model import P_FAULTS
from ..methods.ats_ukf import MODE_INIT, MODE_NAMES, AtsUkf
from ..methods.synthetic_angles import N_COEF, flight_path_alpha, regressors
from ..methods.turbulence_index import TurbulenceIndex
from ..pipeline import Pipeline, register
from ..signals import SignalState
from .airdata_params import AirdataParams
from .airdata_track import SensorTrack

SENSORS = ("airspeed", "aoa", "ssa")
FAULTS = ("airspeed_sensor", "aoa_sensor", "sideslip_sensor")
SERIES_SUFFIX = ("V", "alpha", "beta")
STATE_SERIES = ("V", "alpha", "beta", "phi", "theta", "psi")
LABEL = ("AIRSPEED", "AOA", "SSA")
OUTPUTS = ("airspeed", "aoa", "ssa", "roll", "pitch", "yaw")
IMU = ("ax", "ay", "az", "gyro_x", "gyro_y", "gyro_z")
PATH_MAX_AGE_S = 0.5  # s, GPS down velocity older than this: no flight-path alpha (GPS at >= 5 Hz)
RHO0 = 1.225  # kg/m^3, ISA sea level: qbar when the log has no density (TAS airframes without baro)
START_GRACE_S = 5.0  # s, a required signal never heard is not "stale" this long after the start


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
    #: the thresholds of configs/citation.toml were calibrated on the 100 Hz simulated flights
    #: (docs/sim-airdata.md); faster onboard IMU and vanes are thinned to it
    design_rates_hz = dict.fromkeys(IMU + OUTPUTS, 100.0)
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
        self._synth = params.synthetic()
        self._envelope = params.synthetic_envelope_array()
        self._record_regressors = params.synthetic_angles and not params.synthetic_coef  # for calibrate
        self._force: np.ndarray | None = None
        self.filter: AtsUkf | None = None
        self._pend: tuple[float, np.ndarray] | None = None
        self._t_epoch = math.nan
        self._last_used = dict.fromkeys(OUTPUTS, -math.inf)
        self._tracks = [SensorTrack(i, params) for i in range(P_FAULTS)]
        self._T = tuple(params.threshold)
        self._T0 = np.array(params.threshold, float)
        self._k_turb = np.array(params.turbulence_gain, float) if params.adapt_thresholds else None
        self._turb = TurbulenceIndex(*params.turbulence_tau_s)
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
        self._force = None
        if self._synth is not None:
            self._synth.reset()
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
        self.series["turb"] = self._turb.update(t, v["ay"], v["az"])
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
        if self._k_turb is not None:  # thresholds that follow the weather
            f.T = self._T0 + self._k_turb * self.series["turb"]
            self._T = tuple(f.T.tolist())
        try:
            r = f.step(u, y, dt, avail, self._force)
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
        if r.mode != MODE_INIT and self._synth is not None:
            self._synthetic(te, u, y, avail, sig)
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
                why = self._why_synthetic(i) or (f"C={C[i]:.3g} > T={self._T[i]:.3g}" if C[i] > self._T[i] else
                                                 f"held: the estimate significant, C={C[i]:.3g} <= T={self._T[i]:.3g}")
                msg = f"{SENSORS[i]} sensor fault, {part} ({why}" + (", oscillation" if ofc else "") + ")"
                out.append(Verdict(FAULTS[i], SENSORS[i], True, "critical", msg, short, est,
                                   {"C": C[i], "T": self._T[i], "ofc": ofc, "mode": mode}))
            else:
                out.append(Verdict(FAULTS[i], SENSORS[i], False, "critical",
                                   evidence={"C": C[i], "T": self._T[i]}))
        return out

    def _synthetic(self, te: float, u: np.ndarray, y: np.ndarray, avail: np.ndarray, sig: SignalState) -> None:
        """The second residual generator (methods.synthetic_angles) on this epoch's vanes, with the
        filter's airspeed (fault-corrected once the airspeed sensor is flagged); its flags set the
        filter's F_A at the next step."""
        if not (avail[1] and avail[2]):
            return
        v, tm = sig.value, sig.time
        V = float(self.filter.x[0]) if self.filter is not None else y[0]
        qbar = 0.5 * v.get("rho", RHO0) * V * V
        path_ok = te - tm.get("vd", -math.inf) <= PATH_MAX_AGE_S
        a_path = flight_path_alpha(y[4], y[3], y[2], v.get("vd", 0.0), V) if path_ok else math.nan
        rows = regressors(u[1], u[2], u[3], u[4], u[5], V, qbar, a_path, self._envelope)[0]
        syn, s = self._synth, self.series
        fl = syn.update(te, float(y[1]), float(y[2]), rows, path_ok, qbar)
        s["qbar"] = qbar
        if self._record_regressors:  # calibrate fits the coefficients on the smoothed columns
            for k, name in enumerate(("lift", "path", "side")):
                for j in range(1, N_COEF):
                    s[f"x{j}_{name}"] = float(syn.rows[k, j])
                s[f"y_{name}"] = float(syn.y[k])
            s["noise_x"] = syn.regressor_noise(self.params.sigma_accel, qbar)
            s["syn_armed"] = float(syn.armed)
            return
        d = syn.deviation
        s["d_lift"], s["d_path"], s["d_side"], s["llr_path"] = float(d[0]), float(d[1]), float(d[2]), syn.llr
        s["syn_gate"], s["syn_armed"], s["syn_inside"] = float(syn.gate), float(syn.armed), float(syn.inside)
        self._force = np.array([False, bool(fl[0]), bool(fl[1])])

    def _why_synthetic(self, i: int) -> str:
        """The message part of a flag set by the synthetic angles ("" if not theirs)."""
        syn = self._synth
        if syn is None or i == 0 or not syn.flags[i - 1]:
            return ""
        dev, what = (syn.deviation[0], "the lift and the flight path") if i == 1 else (syn.deviation[2],
                                                                                       "the side force")
        return f"the vane {math.degrees(dev):+.1f} deg from {what}, > {math.degrees(syn.limits[i - 1]):.1f} deg"

    # ---- dashboard (Pipeline.display / state_text)
    def display(self, sig: SignalState) -> list[tuple[str, float | None, str]]:
        s = self.series
        return [("UKF V", s.get("V"), "m/s"), ("UKF alpha", math.degrees(s.get("alpha", math.nan)), "deg"),
                ("UKF beta", math.degrees(s.get("beta", math.nan)), "deg")]

    def state_text(self) -> str:
        m = self.series.get("mode")
        return "" if m is None or m != m else str(MODE_NAMES.get(int(m), m))
