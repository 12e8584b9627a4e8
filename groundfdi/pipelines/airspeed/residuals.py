"""The residuals of the ``airspeed`` pipeline, one airspeed sample at a time.

Density and true airspeed, flight detection, the wind EKF's start from the least-squares wind
triangle, the EKF (R1, (13)/(17)) and thrust-observer (R2, (36)/(37)) steps, R3 = R2 - R1 (38),
R5 (the IMU's body-x specific force against the thrust model), the block means the GLRT
samples and the turbulence index. Each step ends in a frozen ``Residuals`` value; what the
tests decide from it is ``checks.py``'s business.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ...atmosphere import G0, RHO0, isa_density, tas_from_ias
from ...methods.synthetic_angles import flight_path_alpha
from ...methods.thrust_observer import ThrustObserver
from ...methods.weibull_threshold import RunningRMS
from ...methods.wind_ekf import WindEKF, WindEKFTuning, WindTriangleLS
from ...signals import SignalState
from .params import (
    DAMPING_RANGE,
    DENSITY_MAX_AGE_S,
    ESTIMATE_MIN_SAMPLES,
    LOAD_FACTOR_COS_FLOOR,
    MODEL_START_MAX_GAP,
    WIND_SIGMA_FLOOR,
    WIND_SOLVE_EVERY,
    WIND_SPEED_FLOOR,
    AirspeedParams,
    thrust_model,
)


class Inputs(NamedTuple):
    """One airspeed sample's inputs, in the units of the model."""

    v_pitot: float  # true airspeed of the pitot [m/s]
    vg: float  # GPS ground speed [m/s]
    course: float  # GPS course over ground [rad]
    n: float  # engine speed [rev/s]
    pitch: float  # [rad]
    rho: float  # air density [kg/m^3]
    alpha: float  # angle of attack (two-parameter form only, else 0) [rad]


class Residuals(NamedTuple):
    """What one step measured: the residuals and the samples the tests take from them."""

    r1: float  # pitot vs GPS + wind (0 until the wind is known)
    r2: float  # pitot vs thrust model
    r3: float  # GPS + wind vs thrust model
    r5: float  # IMU body-x specific force vs thrust model, about its running mean (nan: no fresh ax)
    block: np.ndarray | None  # block means of R1, R2, R3 when a block completed at this sample
    turbulence: float  # turbulence index s [m/s^2]
    cx_imu: float = math.nan  # C_x of (28) as the IMU sees it: (ax - F_T/m) / F_1 at the pitot airspeed


def stale_reason(p: AirspeedParams, t: float, sig: SignalState) -> str:
    """Why the inputs cannot be used at ``t`` ("" when they can)."""
    time = sig.time
    for names, max_age, what in ((("groundspeed", "course"), p.gps_max_age_s, "no GPS velocity"),
                                 (("engine_speed",), p.rpm_max_age_s, "no engine speed"),
                                 (("pitch",), p.attitude_max_age_s, "no attitude")):
        for n in names:
            ts = time.get(n)
            if ts is None:
                return f"{what} ({n} never received)"
            if t - ts > max_age:
                return f"{what} ({n} {t - ts:.1f} s old)"
    return ""


def air_density(t: float, val: dict[str, float], tr: dict[str, float]) -> float:
    """Measured density, else ISA at the altitude, else ISA sea level (the fresher signal first)."""
    if "rho" in val and t - tr["rho"] < DENSITY_MAX_AGE_S:
        return val["rho"]
    if "alt" in val and t - tr["alt"] < DENSITY_MAX_AGE_S:
        return isa_density(val["alt"])
    return RHO0


class ResidualGenerator:
    """The estimators of R1, R2, R5 and the block means, for one flight at a time."""

    def __init__(self, p: AirspeedParams, profile: Any) -> None:
        self.p = p
        self._ias = profile.telemetry.airspeed_kind == "IAS"
        self.flight_speed = profile.airframe.in_flight_speed
        tuning = WindEKFTuning(p.q_wind_speed, p.q_wind_dir, p.q_scale, p.r_pitot, p.innovation_clip,
                               (p.scale0 - p.scale_bound, p.scale0 + p.scale_bound))
        self.ekf = WindEKF(tuning, (0.0, 0.0, p.scale0), (p.wind_speed0_var, p.wind_dir0_var, p.scale0_var))
        self.observer = ThrustObserver(thrust_model(profile, p), gain=p.observer_gain,
                                       adaptation_gain=p.adaptation_gain, theta_uu=p.theta_uu0,
                                       theta_uua=p.theta_uua0, theta_max=p.theta_max,
                                       two_parameter=p.two_parameter)
        self.observer.open_loop_when_frozen = p.freeze_open_loop
        self.observer.alpha_input = p.two_parameter and not p.theta_uua_adapt
        self.observer.theta_uuaa = p.theta_uuaa0 if self.observer.alpha_input else 0.0
        self._cx_alpha2 = self.observer.theta_uuaa  # R5's alpha^2 term: the same calibrated coefficient
        self.turbulence = RunningRMS(p.weather_tau_s, p.weather_mean_tau_s)
        self._t_az = -math.inf
        self._wind_ls = WindTriangleLS()
        self.wind_known = False
        self.flying_since: float | None = None
        self._acc = [0.0, 0.0, 0.0]  # block sums of R1, R2, R3
        self._acc_n = 0
        self._raw = np.zeros((2, p.window * p.block))  # raw R1, R2 for the fault estimate
        self._raw_pos = 0
        self._raw_n = 0  # samples since the estimators froze (the fault's onset, as far as the tests know)
        self._r5_offset = 0.0  # running mean of R5 (accelerometer bias, the airframe's drag offset)
        self._r5_age = 0.0

    def tas(self, v: float, rho: float | None) -> float:
        """The pitot reading as TAS (converted from IAS with the density when the profile says IAS)."""
        return tas_from_ias(v, rho) if self._ias and rho else v

    # ------------------------------------------------------------------ phases of a step
    def inputs(self, t: float, sig: SignalState) -> Inputs:
        val = sig.value
        rho = air_density(t, val, sig.time)
        v = self.tas(val["airspeed"], rho)
        return Inputs(v, val["groundspeed"], val["course"], val["engine_speed"], val["pitch"], rho,
                      self.alpha(t, sig, v) if self.p.two_parameter else 0.0)

    def alpha(self, t: float, sig: SignalState, v: float) -> float:
        """Angle of attack for (28): the vane's when fresh, else the pitch minus the flight-path angle
        (``methods.synthetic_angles.flight_path_alpha`` with no sideslip; the GPS vertical speed; a
        vertical gust is noise here), else 0 (the one-parameter model)."""
        val, tr = sig.value, sig.time
        if "aoa" in val and t - tr["aoa"] <= self.p.attitude_max_age_s:
            return val["aoa"]
        if "vd" in val and t - tr["vd"] <= self.p.gps_max_age_s:
            return float(flight_path_alpha(val["pitch"], val.get("roll", 0.0), 0.0, val["vd"], v))
        return 0.0

    def landed(self) -> None:
        """On the ground or on the launch: nothing to diagnose."""
        self.flying_since = None

    def start_flight(self, t: float, inp: Inputs) -> bool:
        """True at the first sample of a flight: the observer starts from the thrust-model
        airspeed (the pitot may already be blocked), unless the model is far from the ground
        speed (accelerating on the launch: no equilibrium yet)."""
        if self.flying_since is not None:
            return False
        self.flying_since = t
        obs = self.observer
        if not (obs.initialise_from_model(inp.n, inp.pitch, inp.rho) and abs(obs.u_hat - inp.vg) < MODEL_START_MAX_GAP):
            obs.initialise(inp.vg)
        return True

    def find_wind(self, t: float, inp: Inputs) -> bool:
        """Until the wind is known, gather the least-squares wind triangle; True at the sample
        the EKF starts from it (R1 then starts from an empty block)."""
        if self.wind_known:
            return False
        p = self.p
        ls = self._wind_ls
        ls.add(inp.v_pitot, p.scale0, inp.vg, inp.course)
        sol = ls.solve() if ls.n % WIND_SOLVE_EVERY == 0 else None
        if sol is None or not (sol[2] < p.wind_init_sigma or t - self.flying_since > p.wind_init_max_s):
            return False
        ekf = self.ekf
        ekf.x[:] = (sol[0], sol[1], p.scale0)
        var = max(sol[2], WIND_SIGMA_FLOOR) ** 2
        ekf.P[:] = np.diag([var, var / max(sol[0], WIND_SPEED_FLOOR) ** 2, p.scale0_var])
        self.wind_known = True
        self.restart_blocks()
        return True

    def measure(self, t: float, dt: float, inp: Inputs, sig: SignalState) -> Residuals:
        """R1, R2, R3 (17), (37), (38), the block means, the turbulence index and R5."""
        p = self.p
        frozen = self.ekf.frozen
        r1 = self.ekf.step(inp.v_pitot, inp.vg, inp.course, dt) if self.wind_known else 0.0
        r2 = self.observer.step(inp.v_pitot, inp.n, inp.pitch, inp.rho, dt, inp.alpha)
        r3 = r2 - r1
        acc = self._acc
        acc[0] += r1
        acc[1] += r2
        acc[2] += r3
        self._acc_n += 1
        block = None
        if self._acc_n >= p.block:
            block = np.array(acc) / self._acc_n
            self.restart_blocks()
        val, tr = sig.value, sig.time
        if "az" in val and tr["az"] > self._t_az:
            # vertical specific force minus the coordinated-flight load factor: gusts, not manoeuvres
            az_gust = val["az"] + G0 * math.cos(inp.pitch) / max(math.cos(val.get("roll", 0.0)), LOAD_FACTOR_COS_FLOOR)
            self.turbulence.update(az_gust, tr["az"] - self._t_az if self._t_az > -math.inf else 0.0)
            self._t_az = tr["az"]
        raw = self._raw
        raw[0, self._raw_pos] = r1
        raw[1, self._raw_pos] = r2
        self._raw_pos = (self._raw_pos + 1) % raw.shape[1]
        self._raw_n = self._raw_n + 1 if frozen else 0
        r5 = cx_imu = math.nan
        if p.imu_residual and "ax" in val and t - tr["ax"] <= p.imu_max_age_s:
            # with the calibrated drag parameters, not the adapting ones: those follow the pitot (gusts,
            # and a fault until the freeze); the airframe's own offset is in the running mean below
            u = inp.v_pitot
            poly = self.observer.model.polynomial(inp.n, inp.rho)
            c_x = p.theta_uu0 + (p.theta_uua0 + self._cx_alpha2 * inp.alpha) * inp.alpha
            r5 = val["ax"] - self.observer.model.force(poly, u, c_x)
            f1 = poly[2] * u * u
            if f1 > 0.0:  # what calibrate fits theta_uu0, theta_uua0 to (two-parameter form)
                cx_imu = (val["ax"] - poly[0] - poly[1] * u) / f1
            if not frozen and dt > 0.0:
                self._r5_age += dt
                self._r5_offset += (r5 - self._r5_offset) * dt / min(self._r5_age, p.imu_offset_tau_s)
            r5 -= self._r5_offset
        return Residuals(r1, r2, r3, r5, block, self.turbulence.value, cx_imu)

    # ------------------------------------------------------------------ restarts and estimates
    def restart_blocks(self) -> None:
        self._acc[0] = self._acc[1] = self._acc[2] = 0.0
        self._acc_n = 0

    def restart(self) -> None:
        """After a gap: a new flight as far as the tests go (the estimators keep what they learnt)."""
        self.restart_blocks()
        self._raw_pos = 0
        self.flying_since = None

    def pitot_share(self, inp: Inputs) -> tuple[float, float]:
        """(R2's share of a pitot bias, the model's damping lambda): lambda / (L + lambda) with the
        gain term on, 1 with the frozen observer open loop (thrust_observer doc)."""
        obs = self.observer
        lam = min(max(obs.damping(inp.n, inp.rho), DAMPING_RANGE[0]), DAMPING_RANGE[1])
        if obs.frozen and self.p.freeze_open_loop:
            return 1.0, lam
        return lam / (self.p.observer_gain + lam), lam

    def recent(self, i: int) -> float:
        """Median of raw R1 (i = 0) or R2 (1) since the estimators froze (at least
        ``ESTIMATE_MIN_SAMPLES``, at most the GLRT window): the fault's size without the samples
        from before its onset."""
        raw = self._raw[i]
        n = min(max(self._raw_n, ESTIMATE_MIN_SAMPLES), raw.size)
        if n == raw.size:
            return median(raw)  # the median does not depend on the order
        return median(raw[(self._raw_pos - 1 - np.arange(n)) % raw.size])


def median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D array (the same value, nan if there is one) without its wrappers:
    the verdict's estimates take two per step while a fault is diagnosed."""
    n = a.size
    k = n // 2
    part = np.partition(a, (k - 1, k, n - 1)) if n > 2 else np.sort(a)
    if part[-1] != part[-1]:
        return math.nan
    return float(part[k]) if n % 2 else float((part[k - 1] + part[k]) / 2.0)
