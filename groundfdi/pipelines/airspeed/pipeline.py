"""The ``airspeed`` pipeline's step: residuals -> checks -> one diagnosis -> verdicts.

On the shape of PX4's airspeed validator: one airspeed sample per call, each check a small
object owning its flags and timers (``checks.py``), and one function, ``update_diagnosis``,
the only writer of ``diagnosis``.
"""

from __future__ import annotations

import math
from typing import Any

from ...events import Verdict
from ...methods.thrust_observer import gain_lower_bound
from ...pipeline import Pipeline, register
from ...signals import SignalState
from .checks import Decisions, GlrtCheck, GpsCheck, LevelCheck, LevelState, ParameterGuard, Triple, decide
from .halt import AdaptationHalt
from .isolation import (
    HYPOTHESES,
    INCONSISTENT,
    Isolation,
    ResetToNormal,
    Signatures,
    evidence,
    isolate,
    pitot_only_misfit,
)
from .params import AirspeedParams, thrust_model
from .residuals import Inputs, ResidualGenerator, Residuals, stale_reason
from .response import ResponseCheck
from .triangle import TriangleCheck

#: the pipeline's faults and the sensor each concerns (INCONSISTENT: detected, not yet isolated)
FAULTS = (("airspeed_sensor", "airspeed"), ("gps", "gps"), ("propulsion", "propulsion"), (INCONSISTENT, "airspeed"))
SERIES = ("r1", "r2", "r3", "glrt_r1", "glrt_r2", "glrt_r3", "gamma_r1", "gamma_r2", "gamma_r3", "a_hat", "v_w",
          "psi_w", "u_hat", "theta_uu", "adapting", "turbulence", "armed", "r4_r1", "r4_r2", "level_r1", "level_r2",
          "level_r3", "h_r1", "h_r2", "h_r3", "armed_r1", "level_start", "r5", "level_r5", "h_r5", "gps_incons",
          "chi2_pitot", "chi2_propulsion", "chi2_gps", "alpha", "cx_imu", "response_g", "response_h",
          "response_tau", "response_tau_sd", "triangle_b", "triangle_sd", "triangle_lo", "triangle_h")
#: the two-parameter form's largest angle of attack for the gain bound (63) [rad]
ALPHA_MAX = 0.3
#: what the operator is told where the thrust-model residuals are off
NO_PROPULSION = "propulsion not diagnosable: constant-speed propeller"


@register
class AirspeedPipeline(Pipeline):
    """Hansen & Blanke's pitot diagnosis (groundfdi/pipelines/airspeed/__init__.py)."""

    name = "airspeed"
    triggers = ("airspeed",)
    #: the GLRT blocks and thresholds were calibrated at 25 Hz; below 8 Hz a 12-sample block is
    #: 1.5 s and gusts no longer average out; GPS at 1.7 Hz still detects every logged fault
    #: (benchmarks/rate_effect.py, docs/telemetry.md)
    min_rates_hz = {"airspeed": 8.0, "groundspeed": 1.5}
    #: the GLRT block of 12 samples and the thresholds of configs/banshee.toml are the 25 Hz pitot's
    design_rates_hz = {"airspeed": 25.0}
    params_type = AirspeedParams
    required_signals = ("airspeed", "groundspeed", "course", "engine_speed", "pitch")
    thresholds = {"glrt_r1": "gamma_r1", "glrt_r2": "gamma_r2", "glrt_r3": "gamma_r3", "level_r1": "h_r1",
                  "level_r2": "h_r2", "level_r3": "h_r3", "level_r5": "h_r5", "gps_incons": "gps_check_threshold",
                  "response_g": "response_h", "triangle_lo": "triangle_h"}
    series_units = {**dict.fromkeys(("r1", "r2", "r3", "level_r1", "level_r2", "level_r3", "h_r1", "h_r2", "h_r3",
                                     "v_w", "u_hat", "gps_incons"), "m/s"),
                    "r5": "m/s²", "level_r5": "m/s²", "h_r5": "m/s²", "psi_w": "rad", "alpha": "rad",
                    "response_tau": "s", "response_tau_sd": "s",
                    **dict.fromkeys(("triangle_b", "triangle_sd", "triangle_lo", "triangle_h"), "m/s")}

    @staticmethod
    def check_profile(params: AirspeedParams, profile: Any) -> None:
        """Refuse airframe constants the model needs but lacks, and a gain below the bound (63)."""
        af = profile.airframe
        missing = [k for k in ("mass", "wing_area", "prop_diameter", "max_speed") if getattr(af, k) <= 0]
        if missing:
            raise ValueError(f"the airspeed pipeline needs [airframe] {', '.join(missing)} > 0")
        two = params.two_parameter and params.theta_uua_adapt  # a calibrated alpha term is an input: no bound
        bound = gain_lower_bound(thrust_model(profile, params), rho_max=params.rho_max, u_max=af.max_speed,
                                 n_max=params.engine_speed_max, theta_uu_max=params.theta_max,
                                 theta_uua_max=params.theta_max if two else 0.0, alpha_max=ALPHA_MAX if two else 0.0)
        if params.observer_gain < bound:
            raise ValueError(f"observer_gain L = {params.observer_gain:g} 1/s is below the stability bound "
                             f"(63) L >= {bound:.4g} 1/s (m, S, u_max = max_speed, n_max, theta_max)")

    def __init__(self, params: AirspeedParams, profile: Any) -> None:
        super().__init__(params, profile)
        p = params
        self.residuals = ResidualGenerator(p, profile)
        self.glrt = GlrtCheck(p)
        self.level = LevelCheck(p)
        self.guard = ParameterGuard(p)
        self.gps = GpsCheck(p)
        self.response = ResponseCheck(p)
        self._response = self.response.state
        self.triangle = TriangleCheck(p)
        self._pitot_only = 0.0  # the larger z of the response and triangle tests (armed)
        self._pitot_misfit = 0.0  # their misfit of the hypotheses but the pitot's (isolation.pitot_only_misfit)
        self.halt = AdaptationHalt(p, self.residuals.ekf, self.residuals.observer)
        self.reset_normal = ResetToNormal(p)
        #: the thrust law T(n, V) of (3) holds: R2, R3, R5 carry evidence. A governed constant-speed
        #: propeller holds n while the blade angle carries the power, so thrust is no function of n and V
        #: and those residuals wander with power (docs/airspeed.md, "Constant-speed propellers")
        self.thrust_model = profile.airframe.propeller != "constant_speed"
        self.diagnosis: str | None = None  # "airspeed_sensor" | "gps" | "propulsion" | INCONSISTENT
        self._iso: Isolation | None = None  # the hypotheses at the diagnosis
        self._diag_since = 0.0
        self._fired: tuple[str, ...] = ()
        self._signatures: dict[str, float] = {}  # isolation's hold timers
        self._t_prev: float | None = None
        self.series = dict.fromkeys(SERIES, math.nan)

    @property
    def ekf(self) -> Any:
        return self.residuals.ekf

    @property
    def observer(self) -> Any:
        return self.residuals.observer

    # --------------------------------------------------------------------- step
    def step(self, t: float, sig: SignalState) -> list[Verdict]:
        p: AirspeedParams = self.params
        reason = stale_reason(p, t, sig)
        if reason:
            if not self.stale:
                self._restart_windows()
            self.stale, self.stale_reason = True, reason
            self._t_prev = t
            return []
        self.stale, self.stale_reason = False, ""
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        if dt < 0.0 or dt > p.max_gap_s:
            self._restart_windows()
            dt = 0.0
        gen = self.residuals
        inp = gen.inputs(t, sig)
        if inp.vg < gen.flight_speed:  # on the ground / launch: nothing to diagnose
            gen.landed()
            self.response.reset()
            self.triangle.reset()
            self.series["armed"] = 0.0
            return self._verdicts(t)
        if gen.start_flight(t, inp):
            dt = 0.0
        if gen.find_wind(t, inp):
            self._wind_known(t)
        res = gen.measure(t, dt, inp, sig)
        tri = self.triangle.update(dt, inp.v_pitot, inp.vg, inp.course)
        g = self.glrt.update(res.block, res.turbulence)
        if res.block is not None and not self.halt.frozen:
            self.halt.remember()
        armed = self.glrt.ready and t - gen.flying_since >= p.arm_delay_s
        armed_r1 = armed and gen.wind_known
        gps_state, gps_incons = self.gps.update(t, sig, inp.vg, inp.course)
        lv = self.level.update(t, dt, (res.r1, res.r2, res.r3, res.r5), armed, armed_r1, res.turbulence)
        guards = self.guard.update(float(gen.ekf.x[2]), gen.observer.theta_uu, armed, armed_r1)
        dec = decide(p, g, self.glrt.gamma, lv, guards, armed, armed_r1, self.thrust_model)
        rs = self.response.update(t, dt, inp.v_pitot, inp.vg, sig) if armed else self.response.state
        self._response = rs
        # the pitot-only tests (a pitot that stops following the IMU, a bias against the fixed-scale triangle)
        # feed the isolation only: halting adaptation at half their threshold froze the wind estimate on
        # fault-free flights (the triangle at 0.6 of its threshold on tuning seed 5013), and R1 then swung with
        # the heading (docs/airspeed.md, "Constant-speed propellers"); a diagnosis freezes as before
        self._pitot_only = max(rs.z, tri.z) if armed else 0.0
        self._pitot_misfit = pitot_only_misfit(p, rs.z, tri.b, tri.sd) if armed else 0.0
        self.update_diagnosis(t, inp, res, dec, g, lv, gps_state, armed_r1)
        self._publish(res, g, lv, armed, armed_r1, gps_incons)
        self.series["alpha"] = inp.alpha
        return self._verdicts(t)

    def update_diagnosis(self, t: float, inp: Inputs, res: Residuals, dec: Decisions, g: Triple, lv: LevelState,
                         gps_state: int, armed_r1: bool) -> None:
        """The hypotheses' diagnosis (an unisolated one upgraded by a later clear decision) and the
        reset to normal (47)-(48), or (no diagnosis) the adaptation halt: the only place that writes
        ``diagnosis``."""
        s = self.series
        if self.diagnosis is None or self.diagnosis == INCONSISTENT:
            share, lam = self.residuals.pitot_share(inp)
            sg = Signatures(share, lam, armed_r1, self.thrust_model, self._pitot_only, self._pitot_misfit)
            iso = isolate(self.params, dec, g, self.glrt.gamma, lv, sg, gps_state, self._signatures, t)
            self._signatures = iso.since
            s["chi2_pitot"], s["chi2_propulsion"], s["chi2_gps"] = (iso.fits[k].chi2 for k in HYPOTHESES)
            diag = iso.diagnosis
            if diag is not None and diag != self.diagnosis and not (diag == INCONSISTENT and self.diagnosis):
                upgrade = self.diagnosis is not None
                self.diagnosis, self._diag_since, self._iso = diag, t, iso
                self._fired = evidence(diag, dec, gps_state, self._response.z >= 1.0 and self._pitot_only >= 1.0,
                                       self.triangle.state.z >= 1.0 and self._pitot_only >= 1.0)
                self.reset_normal.arm()
                if not upgrade:
                    self.halt.freeze(t)
        if self.diagnosis is not None:
            r4, cleared = self.reset_normal.update(t, res.r1, res.r2, dec.half)
            s["r4_r1"], s["r4_r2"] = float(r4[0]), float(r4[1])
            if cleared:
                self.diagnosis = None
                self.halt.release()
            return
        s["r4_r1"] = s["r4_r2"] = math.nan
        if self.halt.update(t, dec.half, dec.low):
            self.glrt.reset()
            self.residuals.restart_blocks()

    # ------------------------------------------------------------------ helpers
    def _wind_known(self, t: float) -> None:
        """The EKF starts: R1's tests start over, and a freeze from before (it held nothing the EKF
        had learnt) is lifted; never roll back to before the wind was known."""
        if self.diagnosis is None and self.halt.frozen:
            self.halt.release()
        self.halt.forget()
        self.glrt.reset()
        self.level.reset_r1()

    def _restart_windows(self) -> None:
        """After a gap: the tests start over (the estimators keep what they learnt)."""
        self.glrt.reset()
        self.level.reset()
        self.gps.reset()
        self.reset_normal.restart()
        self.halt.forget()
        self.residuals.restart()
        self.response.reset()

    def _publish(self, res: Residuals, g: Triple, lv: LevelState, armed: bool, armed_r1: bool,
                 gps_incons: float | None) -> None:
        s = self.series
        gen = self.residuals
        x = gen.ekf.x
        s["r1"], s["r2"], s["r3"] = res.r1, res.r2, res.r3
        s["glrt_r1"], s["glrt_r2"], s["glrt_r3"] = g
        s["gamma_r1"], s["gamma_r2"], s["gamma_r3"] = self.glrt.gamma
        s["a_hat"], s["v_w"], s["psi_w"] = float(x[2]), float(x[0]), float(x[1])
        s["u_hat"], s["theta_uu"] = gen.observer.u_hat, gen.observer.theta_uu
        s["adapting"] = 0.0 if self.halt.frozen else 1.0
        s["turbulence"] = res.turbulence
        s["armed"] = 1.0 if armed else 0.0
        s["armed_r1"] = 1.0 if armed_r1 else 0.0
        s["level_start"] = (1.0 if lv.start1 else 0.0) + (2.0 if lv.start2 else 0.0)
        s["level_r1"], s["level_r2"], s["level_r3"], s["level_r5"] = lv.level
        s["h_r1"], s["h_r2"], s["h_r3"], s["h_r5"] = lv.h
        s["r5"] = res.r5
        s["cx_imu"] = res.cx_imu
        if gps_incons is not None:
            s["gps_incons"] = gps_incons
        rs = self._response
        s["response_g"], s["response_tau"] = rs.g, rs.tau
        s["response_tau_sd"] = math.sqrt(rs.tau_var) if rs.tau_var >= 0.0 else math.nan
        s["response_h"] = self.params.response_threshold
        tri = self.triangle.state
        s["triangle_b"], s["triangle_sd"], s["triangle_lo"] = tri.b, tri.sd, tri.lo
        s["triangle_h"] = self.params.triangle_threshold

    def _verdicts(self, t: float) -> list[Verdict]:
        diag = self.diagnosis
        if diag is None:
            return [Verdict(f, sn, False) for f, sn in FAULTS]
        out = []
        fired = "+".join(self._fired)
        note = "" if self.thrust_model else f" ({NO_PROPULSION})"
        recent = self.residuals.recent
        for fault, sensor in FAULTS:
            if diag != fault:
                out.append(Verdict(fault, sensor, False))
                continue
            if fault == "airspeed_sensor":
                err = recent(0)  # pitot minus GPS-plus-wind airspeed
                msg = f"pitot reads {err:+.1f} m/s against GPS+wind{self._response_text()} ({fired} decide H1)"
                est = {"error_mps": round(err, 2), "residuals": list(self._fired), "r2_error_mps": round(recent(1), 2)}
                if "TRI" in self._fired:
                    est["triangle_bias_mps"] = round(self.triangle.state.b, 2)
                if "IMU" in self._fired:
                    est["lag_s"] = round(self._response.tau, 1) if math.isfinite(self._response.tau) else "frozen"
                short = f"{err:+.1f}m/s {fired}"
            elif fault == "gps":
                err = -recent(0)
                msg = f"GPS ground velocity inconsistent by {err:+.1f} m/s ({fired} decide H1)"
                est = {"error_mps": round(err, 2), "residuals": list(self._fired)}
                short = f"GPS {err:+.1f}m/s {fired}"
            elif fault == "propulsion":
                err = recent(1)
                msg = f"thrust model off by {err:+.1f} m/s airspeed ({fired} decide H1)"
                est = {"error_mps": round(err, 2), "residuals": list(self._fired)}
                short = f"PROP {err:+.1f}m/s {fired}"
            else:
                names = {"airspeed_sensor": "pitot", "propulsion": "propulsion", "gps": "GPS"}
                cand = [names[k] for k in (self._iso.candidates if self._iso else ()) if k in names]
                which = " or ".join(cand) if len(cand) > 1 else ("pitot or propulsion" if self.thrust_model
                                                                  else "pitot or GPS")
                msg = f"airspeed inconsistent: {which}, not yet isolated ({fired} decide H1)"
                est = {"candidates": list(self._iso.candidates) if self._iso else [], "residuals": list(self._fired)}
                short = f"AIRSPEED ? {fired}"
            s = self.series
            ev = {k: round(float(s[k]), 3) for k in ("glrt_r1", "glrt_r2", "glrt_r3", "gamma_r1", "gamma_r2",
                                                       "gamma_r3", "a_hat", "theta_uu")}
            ev["since_s"] = round(t - self._diag_since, 2)
            if self._iso is not None:
                ev["chi2"] = {k: round(f.chi2, 2) for k, f in self._iso.fits.items() if math.isfinite(f.chi2)}
            severity = "warning" if fault == INCONSISTENT else "critical"
            out.append(Verdict(fault, sensor, True, severity, msg + note, short, est, ev))
        return out

    def _response_text(self) -> str:
        """What the pitot-only tests say of the pitot, when they took part in the decision."""
        out = ""
        if "TRI" in self._fired:
            out += f", {self.triangle.state.b:+.1f} m/s against the fixed-scale wind triangle"
        if "IMU" in self._fired:
            tau = self._response.tau
            out += (", does not follow the IMU's accelerations (frozen)" if not math.isfinite(tau)
                    else f", lags the IMU's accelerations by ~{tau:.0f} s")
        return out

    # ---- dashboard (Pipeline.display / state_text)
    def display(self, sig: SignalState) -> list[tuple[str, float | None, str]]:
        s = self.series
        rows: list[tuple[str, float | None, str]] = []
        v, r1 = sig.value.get("airspeed"), s.get("r1", math.nan)
        if v is not None and math.isfinite(r1):  # R1 = v_pitot - a D (17): the GPS-plus-wind airspeed
            rows.append(("GPS+wind", self.residuals.tas(v, sig.value.get("rho")) - r1, "TAS"))
        rows.append(("thrust obs", s.get("u_hat"), "TAS"))
        rows.append(("wind est", s.get("v_w"), "m/s"))
        rows.append(("wind from", math.degrees(s.get("psi_w", math.nan) + math.pi) % 360.0, "deg"))
        return rows

    def state_text(self) -> str:
        a = self.series.get("adapting", math.nan)
        if not math.isfinite(a):
            return ""
        state = "adapting" if a >= 0.5 else "FROZEN (adaptation halted)"
        return state if self.thrust_model else f"{state}; {NO_PROPULSION}"
