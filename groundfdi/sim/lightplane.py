"""Light-aircraft flight simulator: an evaluation set the ``airspeed`` pipeline never saw.

An independent model (it shares no code or equation with ``banshee.py`` beyond the ISA
atmosphere and the MIL-F-8785C turbulence intensities) whose truth side has what real
aircraft have and the pipeline's model does not (``lightplane_airframes.py``):
propeller tables C_T(J), C_P(J) with fixed-pitch or governed constant-speed propellers,
an engine power curve with density lapse and lag and the shaft speed from the power
balance through the rotating inertia, a drag polar with flap increments that grows with
the load factor, pitot position error (a function of angle of attack and flaps), ISA
temperature deviations, sensor noise and first-order sensor lags, Dryden-like turbulence
in which a vertical gust changes the angle of attack, wind 0-12 m/s, and an autopilot
(TECS-like total-energy speed / altitude hold, course guidance through the bank) that
flies on the *measured* airspeed, so a pitot fault moves throttle and pitch.

Translational point mass in NED (3 DOF) with first-order angle-of-attack and bank
responses, explicit Euler at 50 Hz; the IMU reports the specific force that moves the
velocity. A flight: take-off run into the wind, climb at V_Y with take-off flaps, then a
square pattern with altitude (and speed) changes between legs. docs/sim-lightplane.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import G0, P0, R_AIR, RHO0, T0
from ..atmosphere import LAPSE as _LAPSE
from ..telemetry.encode import MavEmitter, TlogWriter
from . import EmitterFactory, TruthFault, scenario, truth_path, write_truth
from .banshee import turbulence_intensity
from .lightplane_airframes import AIRFRAMES, LightAirframe
from .lightplane_telemetry import STREAM_FIELDS, emit, sensor_streams
from .lightplane_vanes import AIRFRAME_VANES, VANE_KINDS, fault_offset, quantise, vane_angles

TWO_PI = 2.0 * math.pi
SIM_HZ = 50
_P_EXP = G0 / (R_AIR * _LAPSE)

#: fault kinds: pitot (on the reading the autopilot flies on), propulsion, GPS
PITOT_KINDS = ("step", "ramp", "clog", "lag", "frozen", "leak", "bias_from_takeoff")
PROPULSION_KINDS = ("thrust_loss", "power_drop")
GPS_KINDS = ("gps_velocity_offset", "gps_position_jump")
KINDS = PITOT_KINDS + PROPULSION_KINDS + GPS_KINDS + VANE_KINDS
_VANE_SENSOR = {"aoa": ("aoa_sensor", "aoa", "rad"), "ssa": ("sideslip_sensor", "ssa", "rad"),
                "airspeed": ("airspeed_sensor", "airspeed", "m/s")}


@dataclass(frozen=True)
class Fault:
    """One injected fault (``magnitude`` in m/s for additive pitot kinds and GPS velocity,
    a fraction for clog / leak cap / propulsion, metres for a GPS position jump, rad for the
    vanes' kinds (``lightplane_vanes``: ``tau`` is an oscillation's period))."""

    kind: str
    t_start: float
    magnitude: float
    rate: float = 0.0  #: ramp slope [m/s^2]; leak scale-error growth [1/s]
    tau: float = 0.0  #: lag / clog time constant [s]
    t_end: float | None = None

    def truth(self, sysid: int) -> TruthFault:
        if self.kind in VANE_KINDS:
            sensor, kind = self.kind.split("_")
            fault, sensor, units = _VANE_SENSOR[sensor]
            kind = {"osc": "oscillatory"}.get(kind, kind)
            params = {"rate": self.rate} if self.rate else {"period_s": self.tau} if self.tau else {}
            return TruthFault(sysid, "airdata", fault, kind, self.t_start, self.t_end, self.magnitude,
                              units, sensor=sensor, params=params)
        if self.kind in PITOT_KINDS:
            fault, sensor = "airspeed_sensor", "airspeed"
        elif self.kind in PROPULSION_KINDS:
            fault, sensor = "propulsion", "propulsion"
        else:
            fault, sensor = "gps", "gps"
        units = {"clog": "fraction", "leak": "fraction", "lag": "s", "frozen": "m/s",
                 "thrust_loss": "fraction", "power_drop": "fraction",
                 "gps_position_jump": "m"}.get(self.kind, "m/s")
        params: dict[str, Any] = {}
        if self.rate:
            params["rate"] = self.rate
        if self.tau:
            params["tau_s"] = self.tau
        return TruthFault(sysid, "airspeed", fault, self.kind, self.t_start, self.t_end,
                          self.magnitude, units, sensor=sensor, params=params)


@dataclass(frozen=True)
class Flight:
    """Everything that defines one simulated flight."""

    airframe: str = "trainer750"
    seed: int = 1
    duration_s: float = 900.0
    wind_speed: float = 5.0  #: mean wind [m/s] (0-12)
    wind_dir_to: float = 0.5  #: direction the wind blows towards [rad]
    turbulence: str = "light"  #: "none" | "very_light" | "light" (MIL-F-8785C classes)
    isa_dev_k: float = 0.0  #: ISA temperature deviation [K]
    leg_length_m: float = 3000.0
    pattern_agl_m: float = 300.0
    leg_alt_offsets_m: tuple[float, ...] = (0.0, 100.0, -60.0, 150.0)  #: per leg, repeated
    leg_speed_factors: tuple[float, ...] = (1.0, 1.0, 0.9, 1.0)  #: x cruise IAS, per leg
    turn_right: bool = True
    field_elevation_m: float = 120.0
    home_lat: float = 47.26
    home_lon: float = 11.35
    faults: tuple[Fault, ...] = ()
    telemetry_hz: int | None = None  #: None: the airframe's link rate
    sysid: int = 1
    boot_offset_s: float = 30.0
    #: sideslip dynamics, side force and AoA / sideslip vanes with AOA_SSA telemetry (lightplane_vanes)
    vanes: bool = False


def seeded_flight(airframe: str, seed: int, duration_s: float = 900.0,
                  faults: tuple[Fault, ...] = ()) -> Flight:
    """A flight with wind 0-12 m/s, turbulence very light or light, ISA -10..+15 K and a
    pattern drawn from ``seed``."""
    rng = np.random.default_rng(50_000 + seed)
    offs = tuple(float(x) for x in rng.choice([-120.0, -60.0, 0.0, 60.0, 120.0, 180.0], 4))
    speeds = tuple(float(x) for x in rng.choice([0.9, 1.0, 1.0, 1.1], 4))
    return Flight(airframe=airframe, seed=seed, duration_s=duration_s,
                  wind_speed=float(rng.uniform(0.0, 12.0)), wind_dir_to=float(rng.uniform(0, TWO_PI)),
                  turbulence=("very_light", "light")[seed % 2], isa_dev_k=float(rng.uniform(-10, 15)),
                  leg_length_m=float(rng.uniform(2500.0, 4000.0)), leg_alt_offsets_m=offs,
                  leg_speed_factors=speeds, turn_right=bool(rng.integers(2)), faults=faults)


# ----------------------------------------------------------------------------- faults
class PitotFaults:
    """The pitot faults, applied to the indicated airspeed (after position error, before the
    transducer lag and noise; ``frozen`` holds the reading and the noise stays on it)."""

    def __init__(self, faults: tuple[Fault, ...]) -> None:
        self.faults = [f for f in faults if f.kind in PITOT_KINDS + ("airspeed_osc",)]
        self.state: dict[int, float] = {}

    def apply(self, t: float, ias: float, dt: float) -> tuple[float, bool]:
        """(faulty reading, frozen)."""
        y, frozen = ias, False
        for k, f in enumerate(self.faults):
            if t < f.t_start or (f.t_end is not None and t >= f.t_end):
                continue
            x = t - f.t_start
            kind = f.kind
            if kind == "airspeed_osc":
                y += fault_offset(kind, f.magnitude, f.rate, f.tau, x)
            elif kind in ("step", "bias_from_takeoff"):
                y += f.magnitude
            elif kind == "ramp":
                y += math.copysign(min(f.rate * x, abs(f.magnitude)), f.magnitude)
            elif kind == "leak":  # scale error growing at ``rate`` per s up to ``magnitude``
                y *= 1.0 - min(f.rate * x, f.magnitude)
            elif kind == "clog":  # reading decays towards magnitude x the reading at onset
                y0 = self.state.setdefault(k, y)
                y = y0 * f.magnitude + (y - y0 * f.magnitude) * math.exp(-x / f.tau)
            elif kind == "lag":  # pneumatic first-order lag
                s = self.state.get(k, y)
                s += (y - s) * min(dt / f.tau, 1.0)
                self.state[k] = y = s
            elif kind == "frozen":
                y = self.state.setdefault(k, y)
                frozen = True
        return max(y, 0.0), frozen


def _active(f: Fault, t: float) -> bool:
    return t >= f.t_start and (f.t_end is None or t < f.t_end)


# ----------------------------------------------------------------------------- autopilot
@dataclass
class Tecs:
    """Total-energy control (Lambregts; the structure of ArduPilot's TECS): throttle from the
    specific total-energy rate error, flight-path angle from the energy-balance rate error.
    Speed is the complementary-filtered *measured* airspeed (pitot + IMU acceleration)."""

    thr_trim: float
    climb_max: float
    sink_max: float = 2.5
    k_h: float = 0.12  #: altitude error to climb demand [1/s]
    k_v: float = 0.2  #: speed error to acceleration demand [1/s]
    k_thr_d: float = 0.6  #: throttle damping on the energy-rate error
    k_thr_i: float = 0.004  #: throttle integrator on the energy error [1/(m^2/s^2 s)]
    k_seb_d: float = 0.5
    k_seb_i: float = 0.004
    v_est: float = 0.0
    i_thr: float = 0.0
    i_seb: float = 0.0
    gamma_max: float = math.radians(18.0)

    def step(self, dt: float, v_meas: float, vdot_imu: float, h: float, hdot: float,
             h_dem: float, v_dem: float) -> tuple[float, float]:
        """(throttle 0..1, flight-path angle demand [rad])."""
        if self.v_est <= 0.0:
            self.v_est = v_meas
        self.v_est += dt * (vdot_imu + 1.0 * (v_meas - self.v_est))
        v = max(self.v_est, 10.0)
        climb_dem = min(max(self.k_h * (h_dem - h), -self.sink_max), self.climb_max)
        acc_dem = min(max(self.k_v * (v_dem - v), -1.0), 1.0)
        spe_dot_dem, ske_dot_dem = G0 * climb_dem, v * acc_dem
        spe_dot, ske_dot = G0 * hdot, v * vdot_imu
        ste_dot_err = spe_dot_dem + ske_dot_dem - spe_dot - ske_dot
        ste_err = G0 * (h_dem - h) + 0.5 * (v_dem * v_dem - v * v)
        thr_unclipped = (self.thr_trim + (spe_dot_dem + ske_dot_dem) / (G0 * self.climb_max)
                         + self.k_thr_d * ste_dot_err / (G0 * self.climb_max) + self.i_thr)
        thr = min(max(thr_unclipped, 0.0), 1.0)
        if thr == thr_unclipped or (thr_unclipped > 1.0) != (ste_err > 0.0):  # anti-windup
            self.i_thr = min(max(self.i_thr + self.k_thr_i * ste_err * dt / G0, -0.5), 0.5)
        seb_dot_dem, seb_dot = spe_dot_dem - ske_dot_dem, spe_dot - ske_dot
        seb_err = G0 * (h_dem - h) - 0.5 * (v_dem * v_dem - v * v)
        gamma = (seb_dot_dem + self.k_seb_d * (seb_dot_dem - seb_dot)) / (v * G0) + self.i_seb
        gamma_c = min(max(gamma, -self.gamma_max), self.gamma_max)
        if gamma_c == gamma:
            self.i_seb = min(max(self.i_seb + self.k_seb_i * seb_err * dt / (v * G0), -0.15), 0.15)
        return thr, gamma_c


# ----------------------------------------------------------------------------- the run
@dataclass
class FlightRecord:
    """Sampled sensors (SI, as MavEmitter takes them) and the truth of one flight."""

    flight: Flight
    airframe: LightAirframe
    streams: dict[str, dict[str, np.ndarray]]
    truth: dict[str, np.ndarray]
    faults: list[TruthFault] = field(default_factory=list)
    crash_t: float | None = None


TRUTH_FIELDS = ("t", "tas", "cas", "ias_measured", "alpha", "bank", "gamma", "thrust", "drag",
                "power", "n", "beta", "throttle", "flap", "alt", "rho", "on_ground", "sideslip")


def _isa(h: float, dev_k: float) -> tuple[float, float, float]:
    """(pressure, temperature, density) at altitude ``h`` with a temperature deviation."""
    p = P0 * (1.0 - _LAPSE * h / T0) ** _P_EXP
    temp = T0 - _LAPSE * h + dev_k
    return p, temp, p / (R_AIR * temp)


def run(fl: Flight) -> FlightRecord:
    """Simulate one flight (module docstring); the log ends early if the aircraft hits the ground."""
    if fl.airframe not in AIRFRAMES:
        raise ValueError(f"unknown airframe {fl.airframe!r}; known: {', '.join(AIRFRAMES)}")
    for f in fl.faults:
        if f.kind not in KINDS:
            raise ValueError(f"unknown fault kind {f.kind!r}; known: {', '.join(KINDS)}")
    af = AIRFRAMES[fl.airframe]
    prop, eng = af.propeller, af.engine
    rates = fl.telemetry_hz or af.telemetry_hz
    dec_fast, dec_gps, dec_rpm = SIM_HZ // rates, SIM_HZ // 5, SIM_HZ // 10
    seeds = np.random.SeedSequence([fl.seed, 7_000]).spawn(4)
    rng_turb, rng_pitot, rng_sens, rng_gps = (np.random.default_rng(s) for s in seeds)
    dt = 1.0 / SIM_HZ
    nsteps = int(round(fl.duration_s * SIM_HZ))
    m, S = af.mass, af.wing_area
    wind_n, wind_e = fl.wind_speed * math.cos(fl.wind_dir_to), fl.wind_speed * math.sin(fl.wind_dir_to)
    h_field = fl.field_elevation_m
    sig_h, sig_v, len_h, len_v = turbulence_intensity(fl.turbulence, fl.pattern_agl_m)
    turb_e = rng_turb.standard_normal((nsteps + 1, 3)).tolist()
    pitot_e = rng_pitot.standard_normal(nsteps + 1).tolist()
    gu = gv = gw = 0.0
    pitot = PitotFaults(fl.faults)
    vs = AIRFRAME_VANES[fl.airframe]
    rng_vane = np.random.default_rng(np.random.SeedSequence([fl.seed, 7_001]))
    vane_faults = [f for f in fl.faults if f.kind in VANE_KINDS and not f.kind.startswith("airspeed")]
    psi_b = beta_aero = mu_prev = 0.0  # yaw offset of the body from the mean air path, sideslip
    aoa_v = ssa_v = 0.0  # vane states (first-order response)
    k_vane = 1.0 - math.exp(-1.0 / (SIM_HZ * vs.tau_vane))
    thrust_faults = [f for f in fl.faults if f.kind == "thrust_loss"]
    power_faults = [f for f in fl.faults if f.kind == "power_drop"]

    # pattern: runway into the wind, first leg along it, corners clockwise or anticlockwise
    chi_rwy = (fl.wind_dir_to + math.pi) % TWO_PI if fl.wind_speed > 0.5 else 0.0
    turn = 1.0 if fl.turn_right else -1.0
    corners = []
    cn = ce = 0.0
    for i in range(4):
        corners.append((cn, ce))
        c = chi_rwy + turn * i * math.pi / 2
        cn += fl.leg_length_m * math.cos(c)
        ce += fl.leg_length_m * math.sin(c)
    leg, legs_flown = 0, 0

    # state: on the runway, engine at full-throttle static rpm after the run-up
    pn = pe = 0.0
    h = h_field
    v_along = 0.0  # ground roll speed
    vn = ve = vd = 0.0
    on_ground, airborne_t = True, math.inf
    alpha, mu = math.radians(2.0), 0.0  # body-to-mean-air angle of attack, bank
    flap = af.flap_takeoff_deg
    n = 0.8 * eng.n_rated
    beta = prop.beta_min
    thr_state = thr = 1.0
    tecs = Tecs(thr_trim=0.6, climb_max=af.climb_rate_max)
    n_set = af.n_climb
    h_dem = h_field + fl.pattern_agl_m
    reading_lag = 0.0
    pitot_ar = 0.0
    ias_meas = 0.0
    n_tach = n
    imu_f = [0.0, 0.0, -G0]
    euler_prev: tuple[float, float, float] | None = None
    rates_pqr = (0.0, 0.0, 0.0)
    gps_hist: list[tuple[float, ...]] = []
    gps_lag = int(round(0.2 * SIM_HZ))
    rec: dict[str, list[tuple[float, ...]]] = {k: [] for k in STREAM_FIELDS}
    truth: list[tuple[float, ...]] = []
    crash_t = None
    vdot_imu = 0.0
    hdot_f = 0.0
    v_r_meas = af.v_rotate

    for k in range(nsteps):
        t = k * dt
        p_st, temp, rho = _isa(h, fl.isa_dev_k)
        # --- turbulence (first-order Dryden-like filters in the mean-wind frame, frozen-field time scale)
        e = turb_e[k]
        if sig_h > 0 and not on_ground:
            v_ref = max(math.hypot(vn - wind_n, ve - wind_e), 10.0)
            ph, pv = math.exp(-v_ref * dt / len_h), math.exp(-v_ref * dt / len_v)
            gu = ph * gu + sig_h * math.sqrt(1 - ph * ph) * e[0]
            gv = ph * gv + sig_h * math.sqrt(1 - ph * ph) * e[1]
            gw = pv * gw + sig_v * math.sqrt(1 - pv * pv) * e[2]
        # --- air velocity (mean air path: ground velocity minus mean wind; gusts on top)
        if on_ground:
            vn, ve, vd = v_along * math.cos(chi_rwy), v_along * math.sin(chi_rwy), 0.0
        man, mae, mad = vn - wind_n, ve - wind_e, vd
        v_mean = max(math.sqrt(man * man + mae * mae + mad * mad), 0.5)
        chi_a = math.atan2(mae, man) if v_mean > 1.0 else chi_rwy
        gam_a = math.asin(max(min(-mad / v_mean, 1.0), -1.0))
        # mean-air-path frame (x along the mean air velocity, y right, z down), banked by mu
        cg, sg, cc, sc = math.cos(gam_a), math.sin(gam_a), math.cos(chi_a), math.sin(chi_a)
        xw = (cg * cc, cg * sc, -sg)
        y0 = (-sc, cc, 0.0)
        z0 = (sg * cc, sg * sc, cg)
        cm, sm = math.cos(mu), math.sin(mu)
        yw = tuple(cm * a + sm * b for a, b in zip(y0, z0, strict=True))
        zw = tuple(-sm * a + cm * b for a, b in zip(y0, z0, strict=True))
        ca, sa = math.cos(alpha), math.sin(alpha)
        xb = tuple(ca * a - sa * b for a, b in zip(xw, zw, strict=True))
        zb = tuple(sa * a + ca * b for a, b in zip(xw, zw, strict=True))
        yb = yw
        if fl.vanes and not on_ground:  # body yawed by psi_b (nose right) about z_b
            cp, sp = math.cos(psi_b), math.sin(psi_b)
            xb, yb = (tuple(cp * a + sp * b for a, b in zip(xb, yw, strict=True)),
                      tuple(-sp * a + cp * b for a, b in zip(xb, yw, strict=True)))
        # true air velocity with the gust (gust components along mean wind axes N, E, D)
        van, vae, vad = man - gu, mae - gv, mad - gw
        tas = max(math.sqrt(van * van + vae * vae + vad * vad), 0.1)
        u_b = van * xb[0] + vae * xb[1] + vad * xb[2]
        w_b = van * zb[0] + vae * zb[1] + vad * zb[2]
        alpha_aero = math.atan2(w_b, max(u_b, 0.1))
        if fl.vanes:
            v_b = van * yb[0] + vae * yb[1] + vad * yb[2]
            beta_aero = math.asin(max(min(v_b / tas, 1.0), -1.0)) if not on_ground else 0.0
        qd = 0.5 * rho * tas * tas
        cl = af.lift_coefficient(alpha_aero, flap)
        cd = af.drag_coefficient(cl, flap)
        lift, drag = qd * S * cl, qd * S * cd
        ex = (van / tas, vae / tas, vad / tas)
        # lift direction: -z_b made perpendicular to the air velocity
        dz = zb[0] * ex[0] + zb[1] * ex[1] + zb[2] * ex[2]
        lz = (-(zb[0] - dz * ex[0]), -(zb[1] - dz * ex[1]), -(zb[2] - dz * ex[2]))
        nl = math.sqrt(lz[0] ** 2 + lz[1] ** 2 + lz[2] ** 2) or 1.0
        lz = (lz[0] / nl, lz[1] / nl, lz[2] / nl)
        # --- propulsion: table thrust and power, engine power, shaft-speed balance, governor
        tp_fac = 1.0
        for f in thrust_faults:
            if _active(f, t):
                tp_fac *= 1.0 - f.magnitude
        pw_fac = 1.0
        for f in power_faults:
            if _active(f, t):
                pw_fac *= 1.0 - f.magnitude
        thrust, p_prop = prop.thrust_power(rho, n, max(u_b, 0.0), beta)
        thrust *= tp_fac
        p_eng = eng.power(thr_state, n, rho) * pw_fac
        # --- forces, specific force
        fx = (thrust * xb[0] - drag * ex[0] + lift * lz[0]) / m
        fy = (thrust * xb[1] - drag * ex[1] + lift * lz[1]) / m
        fz = (thrust * xb[2] - drag * ex[2] + lift * lz[2]) / m
        if fl.vanes and not on_ground:  # side force along y_b
            side = qd * S * vs.c_y_beta * beta_aero / m
            fx, fy, fz = fx + side * yb[0], fy + side * yb[1], fz + side * yb[2]
        if on_ground:
            up = -fz  # specific force up from aerodynamics and thrust
            normal = max(G0 - up, 0.0)
            along = fx * math.cos(chi_rwy) + fy * math.sin(chi_rwy)
            a_along = along - af.rolling_friction * normal * (1.0 if v_along > 0.05 else 0.0)
            if v_along <= 0.0 and a_along < 0.0:
                a_along = 0.0
            acc = (a_along * math.cos(chi_rwy), a_along * math.sin(chi_rwy), 0.0)
            spec = (acc[0], acc[1], -G0)
        else:
            acc = (fx, fy, fz + G0)
            spec = (fx, fy, fz)
        f_b = tuple(spec[0] * b[0] + spec[1] * b[1] + spec[2] * b[2] for b in (xb, yb, zb))
        # attitude and body rates (Euler-angle rates)
        if on_ground:
            theta, phi, psi = alpha, 0.0, chi_rwy
        else:
            theta = -math.asin(max(min(xb[2], 1.0), -1.0))
            phi = math.atan2(yb[2], zb[2])
            psi = math.atan2(xb[1], xb[0])
        if euler_prev is not None:
            dphi = (phi - euler_prev[0]) / dt
            dth = (theta - euler_prev[1]) / dt
            dpsi = ((psi - euler_prev[2] + math.pi) % TWO_PI - math.pi) / dt
            rates_pqr = (dphi - dpsi * math.sin(theta),
                         dth * math.cos(phi) + dpsi * math.cos(theta) * math.sin(phi),
                         -dth * math.sin(phi) + dpsi * math.cos(theta) * math.cos(phi))
        euler_prev = (phi, theta, psi)

        # --- sensors the autopilot uses (pitot chain, IMU, baro)
        cas = tas * math.sqrt(rho / RHO0)  # incompressible: equivalent = calibrated airspeed
        ias_true = max(cas + af.pitot_position_error(alpha_aero, flap), 0.0) if cas > 3.0 else cas
        reading, frozen = pitot.apply(t, ias_true, dt)
        reading_lag += (reading - reading_lag) * dt / 0.15  # transducer + tubing lag
        pitot_ar = 0.97 * pitot_ar + 0.243 * 0.15 * pitot_e[k]
        ias_meas = max((reading if frozen else reading_lag) + 0.2 * pitot_e[k] * 0.7 + pitot_ar, 0.0)
        imu_f = [a + (b - a) * dt / 0.03 for a, b in zip(imu_f, f_b, strict=True)]
        if fl.vanes:  # vanes: position error, alignment, response, faults, noise, resolution
            a_loc, b_loc = vane_angles(vs, alpha_aero, beta_aero, *rates_pqr, tas)
            aoa_v += (a_loc - aoa_v) * k_vane
            ssa_v += (b_loc - ssa_v) * k_vane
            aoa_m, ssa_m = aoa_v, ssa_v
            for f in vane_faults:
                if _active(f, t):
                    off = fault_offset(f.kind, f.magnitude, f.rate, f.tau, t - f.t_start)
                    if f.kind.startswith("aoa"):
                        aoa_m += off
                    else:
                        ssa_m += off
            e2 = rng_vane.standard_normal(2)
            aoa_m = quantise(aoa_m + vs.sigma_vane * e2[0], vs.resolution)
            ssa_m = quantise(ssa_m + vs.sigma_vane * e2[1], vs.resolution)
        n_tach += (n - n_tach) * dt / 0.1

        # --- autopilot: TECS on the measured airspeed; course guidance through the bank
        rho_est = _isa(h, 0.0)[2]  # the autopilot's own ISA density from its altitude
        v_meas_tas = ias_meas * math.sqrt(RHO0 / rho_est)
        vdot_imu = imu_f[0] - G0 * math.sin(theta)  # longitudinal acceleration from the IMU
        hdot_f += (-vd - hdot_f) * dt / 0.5
        h_agl = h - h_field
        if on_ground:
            thr = 1.0
            alpha_cmd = math.radians(2.0)
            if ias_meas >= v_r_meas:  # rotate on the measured airspeed
                alpha_cmd = af.alpha_for(0.85 * (af.cl_max + af.dcl_flap * flap), flap)
            mu_cmd = 0.0
        else:
            climbing = t - airborne_t < 25.0 or h_agl < 0.6 * fl.pattern_agl_m and legs_flown == 0
            if flap > 0.0 and h_agl > 100.0:
                flap = max(flap - dt * 2.0, 0.0)  # flaps up at 100 m at 2 deg/s
            if prop.constant_speed and h_agl > 150.0:
                n_set = af.n_cruise
            off = fl.leg_alt_offsets_m[legs_flown % len(fl.leg_alt_offsets_m)] if legs_flown else 0.0
            h_tgt = h_field + fl.pattern_agl_m + off
            h_dem += min(max(h_tgt - h_dem, -2.0 * dt), af.climb_rate_max * 0.8 * dt)
            if climbing:
                v_dem = af.v_climb
                h_dem_eff = h_field + fl.pattern_agl_m + 50.0  # climb at V_Y with full power
            else:
                fac = fl.leg_speed_factors[legs_flown % len(fl.leg_speed_factors)] if legs_flown else 1.0
                v_dem = af.v_cruise * fac
                h_dem_eff = h_dem
            v_dem_tas = v_dem * math.sqrt(RHO0 / rho_est)
            thr, gamma_dem = tecs.step(dt, v_meas_tas, vdot_imu, h, hdot_f, h_dem_eff, v_dem_tas)
            if climbing:
                thr = 1.0
            # inner loop: lift for the demanded flight path (attitude loop; uses no airspeed)
            gam = math.asin(max(min(-vd / max(math.sqrt(vn * vn + ve * ve + vd * vd), 1.0), 1.0), -1.0))
            lift_req = m * (G0 * math.cos(gam) + 1.5 * v_mean * (gamma_dem - gam)) / max(math.cos(mu), 0.5)
            cl_req = lift_req / (0.5 * rho * v_mean * v_mean * S)
            alpha_cmd = min(af.alpha_for(cl_req, flap), af.alpha_for(0.95 * af.cl_max, flap))
            # lateral: follow the leg from corners[leg] to corners[leg+1]
            a0, b0 = corners[leg], corners[(leg + 1) % 4]
            trk = math.atan2(b0[1] - a0[1], b0[0] - a0[0])
            dn, de = pn - a0[0], pe - a0[1]
            along_t = dn * math.cos(trk) + de * math.sin(trk)
            xtrack = -dn * math.sin(trk) + de * math.cos(trk)
            vg = max(math.hypot(vn, ve), 5.0)
            if along_t > fl.leg_length_m - vg * vg / (G0 * math.tan(math.radians(25.0))):
                leg = (leg + 1) % 4
                legs_flown += 1
            chi_cmd = trk - math.atan(xtrack / 400.0)
            chi = math.atan2(ve, vn)
            err = (chi_cmd - chi + math.pi) % TWO_PI - math.pi
            mu_cmd = min(max(math.atan(vg * 0.3 * err / G0), -math.radians(25.0)), math.radians(25.0))

        # --- sampling
        if k % dec_fast == 0:
            vg_true = math.hypot(vn, ve)
            rec["vfr_hud"].append((t, ias_meas, vg_true, psi, thr, h - h_field, -vd))
            rec["attitude"].append((t, phi, theta, psi) + rates_pqr)
            rec["highres_imu"].append((t, *imu_f) + rates_pqr + (p_st,))
            truth.append((t, tas, cas, ias_meas, alpha_aero, mu, gam_a, thrust, drag, p_eng, n, beta, thr,
                          flap, h, rho, float(on_ground), beta_aero))
            if fl.vanes:
                rec["aoa_ssa"].append((t, aoa_m, ssa_m))
        gps_hist.append((pn, pe, h, vn, ve, vd))
        if len(gps_hist) > gps_lag + 1:
            gps_hist.pop(0)
        if k % dec_gps == 0:
            rec["gps"].append((t,) + gps_hist[0])
        if k % dec_rpm == 0:
            rec["rpm"].append((t, n_tach))
        if k % SIM_HZ == 0:
            rec["heartbeat"].append((t,))

        # --- integrate
        thr_state += (thr - thr_state) * dt / eng.tau
        n += (p_eng - p_prop) / (4.0 * math.pi**2 * eng.inertia * max(n, 5.0)) * dt
        n = max(n, 5.0)
        if prop.constant_speed:  # governor: PI on the shaft-speed error, pitch-change rate limited
            beta = min(max(beta + min(max(4.0 * (n - n_set), -10.0), 10.0) * dt, prop.beta_min),
                       prop.beta_max)
        mu_prev, mu = mu, mu + (mu_cmd - mu) * dt / 0.9
        if fl.vanes and not on_ground:  # weathercock into the sideslip; adverse yaw of a roll entry
            psi_b += dt * beta_aero / vs.tau_weathercock - vs.k_adverse * (mu - mu_prev)
        alpha += (alpha_cmd - alpha) * dt / 0.35
        if on_ground:
            v_along = max(v_along + acc[0] * math.cos(chi_rwy) * dt + acc[1] * math.sin(chi_rwy) * dt, 0.0)
            pn += v_along * math.cos(chi_rwy) * dt
            pe += v_along * math.sin(chi_rwy) * dt
            if -fz > G0 and ias_meas >= v_r_meas:
                on_ground, airborne_t = False, t
                tecs.v_est = ias_meas
        else:
            vn += acc[0] * dt
            ve += acc[1] * dt
            vd += acc[2] * dt
            pn += vn * dt
            pe += ve * dt
            h -= vd * dt
            if h < h_field:
                crash_t = t
                break

    streams = sensor_streams(fl, rec, rng_sens, rng_gps)
    tr = np.array(truth)
    return FlightRecord(fl, af, streams, {name: tr[:, i] for i, name in enumerate(TRUTH_FIELDS)},
                        [f.truth(fl.sysid) for f in fl.faults], crash_t)


def write_flight(fl: Flight, out: str | Path) -> tuple[Path, Path, FlightRecord]:
    """Simulate ``fl`` into the tlog ``out`` and its truth file beside it."""
    rec = run(fl)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("wb") as fh:
        emit(rec, MavEmitter(TlogWriter(fh), sysid=fl.sysid, compid=1))
    tp = truth_path(out)
    write_truth(tp, rec.faults, {"simulator": "lightplane", "airframe": fl.airframe, "seed": fl.seed,
                                 "wind_speed": round(fl.wind_speed, 2), "turbulence": fl.turbulence,
                                 "crash_t": rec.crash_t})
    return out, tp, rec


# ----------------------------------------------------------------------------- scenarios
def _register(name: str, doc: str, faults: tuple[Fault, ...], duration_s: float) -> None:
    def fn(factory: EmitterFactory, seed: int) -> list[TruthFault]:
        fl = replace(seeded_flight("trainer750", seed, duration_s, faults), sysid=4)
        rec = run(fl)
        emit(rec, factory(fl.sysid))
        return rec.faults

    fn.__name__ = name
    scenario(name, doc)(fn)


_register("lightplane_nominal", "light aircraft (750 kg, fixed pitch) take-off and square pattern, "
          "no fault (6 min; groundfdi.sim.lightplane)", (), 360.0)
_register("lightplane_step", "light aircraft (750 kg): pitot step +6 m/s at 300 s, the autopilot "
          "flying on it", (Fault("step", 300.0, 6.0),), 420.0)
