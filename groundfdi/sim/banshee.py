"""Banshee-style engine-driven airframe simulator for the ``airspeed`` pipeline.

The aircraft of Hansen & Blanke (hansen-blanke-airspeed-fdi.txt): a delta-wing
target drone with a rear-mounted piston engine and a 26x32 two-bladed propeller,
a pitot tube and no angle-of-attack vane. The model is a 3-D point mass flown by
an autopilot on a square pattern, with a constant wind plus Dryden-like
turbulence, the telemetry contract's sensors and the paper's fault cases.

Model (symbols used throughout, SI units):

* propeller thrust, paper (1)-(4): ``F_T = k_T rho n^2 d_p^4`` with the linear
  thrust coefficient ``k_T = k_T0 + k_T1 J`` of the advance ratio
  ``J = v / (n d_p)`` -- equivalently the bilinear (3)
  ``F_T = T_nn n^2 + T_nv n v`` with ``T_nn = k_T0 rho d_p^4`` and
  ``T_nv = k_T1 rho d_p^3``; ``n`` is the shaft speed [rev/s], ``d_p`` the
  propeller diameter, ``v`` the inflow (air) speed, ``rho`` the density.
  The engine speed follows the throttle ``delta_T`` with a first-order lag:
  ``tau_n dn/dt = n_idle + (n_max - n_idle) delta_T - n``.
* drag, paper (26)-(29): the axial aerodynamic force is
  ``F_Ax = 1/2 rho S u^2 Theta_uu`` with ``Theta_uu = -C_D`` and a drag polar
  ``C_D = C_D0 + K C_L^2`` (constant in straight level flight, as the paper's
  one-parameter model assumes; the induced part grows in turns and climbs).
* lift ``L = 1/2 rho V^2 S (C_L0 + C_La alpha)``; the autopilot commands the
  angle of attack ``alpha`` (first-order lag ``tau_alpha``) and the bank angle
  ``mu`` (first-order lag ``tau_bank``): bank-to-turn heading dynamics.
* translational dynamics in NED: ``m dv/dt = F_T b_x - D e_x - L e_z + m g e_D``
  where ``e_x`` is the air-velocity direction, ``e_z`` the lift axis rotated
  by the bank about ``e_x``, ``b_x`` the body x axis (``e_x`` pitched up by
  ``alpha``); the air velocity is ``v - w`` with the wind ``w``, so the ground
  velocity is the air velocity plus the wind (paper Fig. 3 and (5): ``psi_w``
  is the direction the wind blows towards).
* the IMU measures the specific force ``(F_T b_x - D e_x - L e_z [+ ground
  reaction]) / m`` in body FRD axes (about ``-g`` on z in level flight); the
  body rates come from the Euler angle rates of the simulated attitude.

The simulator runs at ``sim_rate_hz`` (50 Hz, explicit Euler: the specific
force that moves the velocity is exactly the one the IMU reports) and samples
the sensors at integer decimations of it. ``run(params)`` returns every
sensor sample as numpy arrays (the fast path for long statistical
evaluations); ``fly(params, emitter)`` runs the same function and packs the
same samples as MAVLink, so both use identical random draws for a seed.
docs/sim-banshee.md has the equations, constants, turbulence classes and
fault models.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.signal import lfilter

from ..atmosphere import G0, P0, R_AIR, RHO0, T0, isa_density
from ..atmosphere import LAPSE as _LAPSE
from ..telemetry.encode import MavEmitter
from . import T0_UNIX, EmitterFactory, TruthFault, scenario

TWO_PI = 2.0 * math.pi
_P_EXP = G0 / (R_AIR * _LAPSE)

# ----------------------------------------------------------------------------
# constants and parameter objects
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Airframe:
    """Airframe constants (nominal Banshee-like values; see docs/sim-banshee.md)."""

    mass: float = 75.0  #: m [kg], Banshee take-off mass 73-84 kg (Meggitt data sheet [22])
    wing_area: float = 2.5  #: S [m^2], delta wing, 2.49 m span
    prop_diameter: float = 0.66  #: d_p [m], 26 in propeller (paper Sec. III)
    k_t0: float = 0.17  #: k_T0, eq. (4), two-blade NACA propeller, P' = 32/26 (paper Fig. 2)
    k_t1: float = -0.125  #: k_T1, eq. (4): k_T = 0 at J = 1.36
    cd0: float = 0.019  #: zero-lift drag coefficient C_D0
    k_induced: float = 0.05  #: induced drag factor K, C_D = C_D0 + K C_L^2
    cl0: float = 0.02  #: lift coefficient at alpha = 0
    cl_alpha: float = 3.6  #: lift slope C_La [1/rad], low-aspect delta
    alpha_max: float = 0.21  #: alpha at C_L,max [rad] (12 deg); lift saturates above
    n_idle: float = 20.0  #: engine speed at zero throttle [rev/s]
    n_max: float = 125.0  #: engine speed at full throttle [rev/s] (7500 rpm)
    tau_engine: float = 0.6  #: engine speed lag [s]
    tau_bank: float = 0.8  #: bank response lag [s]
    tau_alpha: float = 0.3  #: angle-of-attack (short period) lag [s]
    pitot_cal: float = 1.0  #: pitot calibration factor (the EKF's ``a`` of (6))
    rolling_friction: float = 0.04  #: ground roll friction coefficient

    #: fields varied per seed by ``varied`` (limits and lags of the autopilot loop stay)
    VARIED = ("mass", "wing_area", "k_t0", "k_t1", "cd0", "k_induced", "cl0", "cl_alpha",
              "tau_engine", "tau_bank", "tau_alpha")

    def varied(self, rng: np.random.Generator, spread: float = 0.1,
               pitot_spread: float = 0.02) -> Airframe:
        """A copy with each ``VARIED`` constant scaled by U(1-spread, 1+spread) and the
        pitot calibration by U(1-pitot_spread, 1+pitot_spread)."""
        u = rng.uniform(-1.0, 1.0, len(self.VARIED) + 1)
        changes = {name: getattr(self, name) * (1.0 + spread * float(x))
                   for name, x in zip(self.VARIED, u[:-1], strict=True)}
        changes["pitot_cal"] = self.pitot_cal * (1.0 + pitot_spread * float(u[-1]))
        return replace(self, **changes)

    def thrust(self, rho: float, n: float, v: float) -> float:
        """Propeller thrust ``F_T = T_nn n^2 + T_nv n v`` [N], eqs. (1)-(4)."""
        d = self.prop_diameter
        return rho * d**3 * n * (self.k_t0 * d * n + self.k_t1 * v)

    def drag(self, rho: float, v: float, cl: float) -> float:
        """Drag ``1/2 rho v^2 S (C_D0 + K C_L^2)`` [N]; ``-F_Ax`` of (29)."""
        return 0.5 * rho * v * v * self.wing_area * (self.cd0 + self.k_induced * cl * cl)

    def lift_coefficient(self, alpha: float) -> float:
        return self.cl0 + self.cl_alpha * min(alpha, self.alpha_max)


@dataclass(frozen=True)
class Trim:
    """Straight level flight trim: thrust = drag, lift = weight."""

    tas: float
    rho: float
    alpha: float
    cl: float
    engine_speed: float
    throttle: float
    thrust: float
    drag: float
    advance_ratio: float


def trim(af: Airframe, tas: float, rho: float) -> Trim:
    """Solve level trim at true airspeed ``tas``: ``C_L`` from lift = weight, then the
    engine speed from ``T_nn n^2 + T_nv n v = D`` (positive root) and the throttle."""
    q = 0.5 * rho * tas * tas
    cl = af.mass * G0 / (q * af.wing_area)
    alpha = (cl - af.cl0) / af.cl_alpha
    drag = af.drag(rho, tas, cl)
    d = af.prop_diameter
    a = af.k_t0 * rho * d**4
    b = af.k_t1 * rho * d**3 * tas
    n = (-b + math.sqrt(b * b + 4.0 * a * drag)) / (2.0 * a)
    throttle = (n - af.n_idle) / (af.n_max - af.n_idle)
    return Trim(tas, rho, alpha, cl, n, throttle, af.thrust(rho, n, tas), drag, tas / (n * d))


#: turbulence classes: MIL-F-8785C low-altitude W20 [m/s] (wind speed at 20 ft);
#: very_light is this simulator's own class at half the "light" intensity.
TURBULENCE_W20 = {"none": 0.0, "very_light": 3.86, "light": 7.72, "moderate": 15.43,
                  "severe": 23.15}


def turbulence_intensity(cls: str, h_agl: float) -> tuple[float, float, float, float]:
    """MIL-F-8785C low-altitude Dryden intensities and scale lengths at ``h_agl`` [m].

    ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
    ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` with ``h`` in feet (10-1000 ft).
    Returns (sigma_horizontal, sigma_vertical, L_horizontal, L_vertical) in m/s and m.
    """
    if cls not in TURBULENCE_W20:
        raise ValueError(f"unknown turbulence class {cls!r}; known: {', '.join(TURBULENCE_W20)}")
    h_ft = min(max(h_agl / 0.3048, 10.0), 1000.0)
    base = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * TURBULENCE_W20[cls]
    return (sigma_w / base**0.4, sigma_w, h_ft / base**1.2 * 0.3048, h_ft * 0.3048)


@dataclass(frozen=True)
class Pattern:
    """Square pattern flown clockwise from the home point."""

    leg_length_m: float = 1200.0
    alt_agl_m: float = 150.0
    #: altitude offset [m] added on each leg (legs 0..3 repeat)
    leg_alt_offsets_m: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    first_leg_course: float = 0.0  #: [rad] course of the first leg, from north
    airspeed_cmd: float = 40.0  #: commanded indicated airspeed [m/s] (configs/banshee.toml cruise)
    bank_max: float = math.radians(30.0)
    field_elevation_m: float = 40.0  #: home altitude AMSL
    home_lat: float = 55.79  #: [deg]
    home_lon: float = 11.42  #: [deg]


@dataclass(frozen=True)
class Rates:
    """Telemetry rates [Hz]; each must divide ``sim_rate_hz``."""

    sim_rate_hz: int = 50
    vfr_hud: float = 25.0
    attitude: float = 10.0
    highres_imu: float = 10.0
    gps: float = 5.0
    global_position: float = 5.0
    rpm: float = 10.0
    scaled_pressure: float = 5.0
    heartbeat: float = 1.0
    wind: float = 1.0

    def decimation(self, name: str) -> int:
        rate = getattr(self, name)
        k = self.sim_rate_hz / rate
        if rate <= 0 or abs(k - round(k)) > 1e-9:
            raise ValueError(f"rate {name}={rate} Hz does not divide sim rate {self.sim_rate_hz}")
        return int(round(k))


@dataclass(frozen=True)
class Sensors:
    """Sensor noise (1-sigma) and resolution; typical small-UAV parts (docs/sim-banshee.md)."""

    pitot_flow_noise: float = 0.2  #: [m/s] white, probe flow noise (stops when clogged)
    pitot_dp_noise: float = 1.0  #: [Pa] transducer noise (MS4525DO class)
    pitot_dp_lsb: float = 0.5  #: [Pa] transducer resolution
    gps_vel_white: float = 0.05  #: [m/s] per axis
    gps_vel_gm: float = 0.05  #: [m/s] per axis, Gauss-Markov
    gps_vel_tau: float = 5.0  #: [s]
    gps_pos_gm: float = 1.0  #: [m] horizontal, Gauss-Markov
    gps_alt_gm: float = 2.0  #: [m]
    gps_pos_tau: float = 30.0  #: [s]
    gps_latency_s: float = 0.1  #: age of the GPS solution when reported
    baro_alt_noise: float = 0.3  #: [m] white on the autopilot's baro altitude
    press_noise: float = 2.0  #: [Pa] static pressure
    accel_noise: float = 0.15  #: [m/s^2] white incl. engine vibration
    accel_bias: float = 0.05  #: [m/s^2] per-flight bias (1-sigma)
    accel_lsb: float = 0.0048  #: [m/s^2] (+-16 g, 16 bit)
    gyro_noise: float = 0.005  #: [rad/s]
    gyro_bias: float = 0.002  #: [rad/s]
    gyro_lsb: float = 0.00107  #: [rad/s] (+-2000 deg/s, 16 bit)
    att_noise: float = 0.0035  #: [rad] attitude estimate noise (0.2 deg)
    rate_noise: float = 0.003  #: [rad/s] ATTITUDE body rates
    rpm_noise: float = 10.0  #: [rev/min]
    wind_est_noise: float = 0.3  #: [m/s] autopilot's wind estimate (WIND message)


@dataclass(frozen=True)
class Fault:
    """One injected fault.

    ``kind``: ``step`` (45) / ``ramp`` (46) [m/s added to the pitot reading];
    ``clog`` (``mode`` "trapped": the total pressure is trapped, the reading follows
    static pressure; "frozen": the reading holds); ``gradual_clog`` (reading falls by
    ``magnitude`` (fraction) over ``rise_s`` with a growing pneumatic lag, Fig. 12);
    ``leak`` (reading low by a factor growing linearly to ``magnitude`` over ``rise_s``);
    ``icing`` (factor grows to ``magnitude`` over ``rise_s``, holds ``hold_s``, melts
    over ``melt_s``); ``blocked`` (reading low by ``magnitude`` from ``t_start``,
    usually 0: partly blocked at take-off); ``gps_step`` (bias [m/s] on GPS ground
    speed along the course); ``thrust_loss`` (true thrust scaled by 1 - magnitude,
    engine speed unaffected).
    """

    kind: str
    t_start: float
    magnitude: float
    rate: float = 0.5  #: ramp slope s_r [m/s^2]
    rise_s: float = 60.0
    hold_s: float = 0.0
    melt_s: float = 60.0
    mode: str = "trapped"
    t_end: float | None = None  #: fault removed at this time (step, ramp, gps_step, thrust_loss)
    detect_within_s: float | None = None

    KINDS = ("step", "ramp", "clog", "gradual_clog", "leak", "icing", "blocked", "gps_step",
             "thrust_loss")


@dataclass(frozen=True)
class FlightParams:
    """Everything that defines one simulated flight."""

    duration_s: float = 240.0
    seed: int = 1
    wind_speed: float = 6.0  #: [m/s] mean wind, 0-12
    wind_dir_to: float = math.radians(250.0)  #: [rad] direction the wind blows towards
    turbulence: str = "light"
    pattern: Pattern = field(default_factory=Pattern)
    faults: tuple[Fault, ...] = ()
    rates: Rates = field(default_factory=Rates)
    sensors: Sensors = field(default_factory=Sensors)
    airframe: Airframe = field(default_factory=Airframe)
    airframe_spread: float = 0.1  #: +-fraction for per-seed variation; 0 = airframe as given
    takeoff: bool = False  #: start at standstill on the runway (else airborne in trim)
    sysid: int = 1
    boot_offset_s: float = 42.0  #: boot clock = t + boot_offset_s
    record_truth: bool = True


# ----------------------------------------------------------------------------
# flight data (fast path output)
# ----------------------------------------------------------------------------

#: message streams, their emission order within one time step and record-time latency [s]
#: (HEARTBEAT first, so a reader knows the aircraft; then the messages with a boot time, so a
#: decoder has the boot clock before the first message without one; VFR_HUD last, so a
#: pipeline triggered by the airspeed has every other input of the tick)
_STREAMS: tuple[tuple[str, str, float], ...] = (
    ("heartbeat", "heartbeat", 0.0),
    ("gps", "gps_raw_int", 0.001),
    ("global_position", "global_position_int", 0.002),
    ("scaled_pressure", "scaled_pressure", 0.003),
    ("highres_imu", "highres_imu", 0.004),
    ("attitude", "attitude", 0.005),
    ("wind", "wind", 0.0055),
    ("rpm", "rpm", 0.006),
    ("vfr_hud", "vfr_hud", 0.007),
)
STREAM_LATENCY = {name: lat for name, _, lat in _STREAMS}


#: true values recorded at each VFR_HUD sample (``FlightData.truth``)
TRUTH_FIELDS = ("t", "tas", "ias", "pitot_clean", "pitot_faulty", "wind_n", "wind_e", "wind_d",
                "vn", "ve", "vd", "alt", "engine_speed", "thrust", "drag", "alpha", "bank", "rho",
                "on_ground")


@dataclass
class FlightData:
    """Sampled sensors of one flight, SI, as the MavEmitter takes them.

    ``streams[name]`` maps field -> array; ``"t"`` is the sample time in seconds since
    the log's first record (record time ``T0_UNIX + t``, boot clock ``t + boot_offset_s``).
    ``truth`` (when recorded) holds true values at the ``vfr_hud`` samples.
    """

    params: FlightParams
    airframe: Airframe
    trim: Trim
    streams: dict[str, dict[str, np.ndarray]]
    truth: dict[str, np.ndarray]
    faults: list[TruthFault]
    #: time the aircraft hit the ground (the log ends there), None if it did not
    crash_t: float | None = None

    def signals(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The telemetry contract's SI signals as a decoder would produce them from the
        packed log (preferred fields, MAVLink quantisation applied): name -> (t_boot, value).
        Times are sample times on the boot clock; VFR_HUD, RPM and WIND carry no boot
        time in MAVLink and are given their sample time too (their records follow it by
        at most 7 ms)."""
        s = self.streams
        off = self.params.boot_offset_s
        f32 = np.float32
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        v = s["vfr_hud"]
        tb = v["t"] + off
        out["airspeed"] = (tb, v["airspeed"].astype(f32).astype(float))
        out["throttle"] = (tb, np.clip(np.round(100 * v["throttle"]), 0, 100) / 100.0)
        g = s["gps"]
        tb = g["t"] + off
        out["groundspeed"] = (tb, np.maximum(0, np.round(g["groundspeed"] * 100)) / 100.0)
        cog = np.round(np.degrees(g["course"]) % 360.0 * 100) % 36000
        out["course"] = (tb, np.radians(cog / 100.0))
        for k in ("lat", "lon"):
            out[k] = (tb, np.round(g[k] * 1e7) / 1e7)
        p = s["global_position"]
        tb = p["t"] + off
        for k in ("vn", "ve", "vd"):
            out[k] = (tb, np.round(p[k] * 100) / 100.0)
        alt = np.round(p["alt"] * 1000) / 1000.0
        out["alt"] = (tb, alt)
        out["rho"] = (tb, np.array([isa_density(a) for a in alt.tolist()]))  # as the decoder
        a = s["attitude"]
        tb = a["t"] + off
        for k in ("roll", "pitch", "yaw", "p", "q", "r"):
            out[k] = (tb, a[k].astype(f32).astype(float))
        m = s["highres_imu"]
        tb = m["t"] + off
        for k, src in (("ax", "ax"), ("ay", "ay"), ("az", "az"), ("gyro_x", "p"),
                       ("gyro_y", "q"), ("gyro_z", "r")):
            out[k] = (tb, m[src].astype(f32).astype(float))
        r = s["rpm"]
        out["engine_speed"] = (r["t"] + off, (r["engine_speed"] * 60.0).astype(f32) / 60.0)
        sp = s["scaled_pressure"]
        tb = sp["t"] + off
        out["press_abs"] = (tb, (sp["press_abs"] / 100.0).astype(f32).astype(float) * 100.0)
        out["press_diff"] = (tb, (sp["press_diff"] / 100.0).astype(f32).astype(float) * 100.0)
        out["temperature"] = (tb, np.round((sp["temperature"] - 273.15) * 100) / 100 + 273.15)
        w = s["wind"]
        out["wind_speed"] = (w["t"] + off, w["speed"].astype(f32).astype(float))
        frm = ((np.degrees(w["dir_to"]) + 180.0) % 360.0).astype(f32).astype(float)
        out["wind_dir_to"] = (w["t"] + off, np.radians((frm + 180.0) % 360.0))
        return out

    def records(self) -> Iterator[tuple[float, str, int]]:
        """(record time since first record, stream name, sample index) in the order the
        messages are written to the log."""
        ts, order, idx = [], [], []
        for k, (name, _, lat) in enumerate(_STREAMS):
            t = self.streams[name]["t"]
            ts.append(t + lat)
            order.append(np.full(t.size, k))
            idx.append(np.arange(t.size))
        t_all = np.concatenate(ts)
        o_all = np.concatenate(order)
        i_all = np.concatenate(idx)
        perm = np.lexsort((o_all, t_all))
        names = [s[0] for s in _STREAMS]
        for j in perm:
            yield float(t_all[j]), names[o_all[j]], int(i_all[j])


# ----------------------------------------------------------------------------
# fault models
# ----------------------------------------------------------------------------


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


class _PitotFaults:
    """Applies the airspeed-sensor faults to the clean pitot reading (IAS, m/s)."""

    def __init__(self, faults: tuple[Fault, ...]) -> None:
        self.faults = [f for f in faults
                       if f.kind in ("step", "ramp", "clog", "gradual_clog", "leak", "icing",
                                     "blocked")]
        self.trapped_total: dict[int, float] = {}
        self.frozen: dict[int, float] = {}
        self.lagged: dict[int, float] = {}

    def reduction(self, f: Fault, t: float) -> float:
        """Fractional reading loss of the multiplicative kinds at time t."""
        x = t - f.t_start
        if x < 0.0:
            return 0.0
        if f.kind == "leak":
            return f.magnitude * min(x / f.rise_s, 1.0)
        if f.kind == "gradual_clog":
            return f.magnitude * _smoothstep(x / f.rise_s)
        if f.kind == "icing":
            if x < f.rise_s:
                return f.magnitude * _smoothstep(x / f.rise_s)
            x -= f.rise_s + f.hold_s
            return f.magnitude * (1.0 - _smoothstep(x / f.melt_s))
        if f.kind == "blocked":
            return f.magnitude
        return 0.0

    def apply(self, t: float, ias: float, p_static: float, dt: float) -> tuple[float, bool]:
        """Return (faulty clean reading, flow-noise blocked)."""
        reading = ias
        blocked = False
        for k, f in enumerate(self.faults):
            if t < f.t_start or (f.t_end is not None and t >= f.t_end):
                continue
            kind = f.kind
            if kind == "step":
                reading += f.magnitude
            elif kind == "ramp":
                reading += math.copysign(min(f.rate * (t - f.t_start), abs(f.magnitude)),
                                         f.magnitude)
            elif kind == "clog":
                blocked = True
                if f.mode == "frozen":
                    reading = self.frozen.setdefault(k, reading)
                else:
                    q = 0.5 * RHO0 * reading * reading
                    pt = self.trapped_total.setdefault(k, p_static + q)
                    dp = pt - p_static
                    reading = math.copysign(math.sqrt(2.0 * abs(dp) / RHO0), dp)
            else:
                reading *= 1.0 - self.reduction(f, t)
                if kind == "gradual_clog":
                    tau = 3.0 * self.reduction(f, t) / max(f.magnitude, 1e-9)
                    y = self.lagged.get(k, reading)
                    if tau > 1e-3:
                        y += (reading - y) * min(dt / tau, 1.0)
                    else:
                        y = reading
                    self.lagged[k] = y
                    reading = y
        return reading, blocked


def _truth_faults(p: FlightParams, realised: dict[int, float]) -> list[TruthFault]:
    out: list[TruthFault] = []
    for k, f in enumerate(p.faults):
        pars: dict[str, Any] = {}
        t_end = f.t_end
        if f.kind in ("gps_step",):
            fault, sensor, kind, units = "gps", "gps", "step", "m/s"
        elif f.kind == "thrust_loss":
            fault, sensor, kind, units = "propulsion", "propulsion", "thrust_loss", "fraction"
        else:
            fault, sensor, kind = "airspeed_sensor", "airspeed", f.kind
            units = "m/s" if f.kind in ("step", "ramp") else "fraction"
            if f.kind == "ramp":
                pars["rate"] = f.rate
            if f.kind == "clog":
                pars["mode"] = f.mode
                units = "m/s"
            if f.kind in ("gradual_clog", "leak", "icing"):
                pars["rise_s"] = f.rise_s
            if f.kind == "icing":
                pars.update(hold_s=f.hold_s, melt_s=f.melt_s)
                t_end = f.t_start + f.rise_s + f.hold_s + f.melt_s
            if k in realised:
                pars["max_abs_error_mps"] = round(realised[k], 3)
        magnitude = f.magnitude
        if f.kind == "clog":
            magnitude = round(realised.get(k, 0.0), 3)
        out.append(TruthFault(p.sysid, "airspeed", fault, kind, f.t_start, t_end, magnitude,
                              units, sensor=sensor, detect_within_s=f.detect_within_s,
                              params=pars))
    return out


# ----------------------------------------------------------------------------
# the simulation
# ----------------------------------------------------------------------------


def _wrap(a: float) -> float:
    return (a + math.pi) % TWO_PI - math.pi


def _isa_pressure(h: float) -> float:
    return P0 * (1.0 - _LAPSE * h / T0) ** _P_EXP


class _Noise:
    """Chunked standard-normal draws from one generator (same sequence for any length)."""

    def __init__(self, rng: np.random.Generator, width: int, chunk: int = 4096) -> None:
        self.rng, self.width, self.chunk = rng, width, chunk
        self.buf = rng.standard_normal((chunk, width)).tolist()
        self.i = 0

    def next(self) -> list[float]:
        if self.i == self.chunk:
            self.buf = self.rng.standard_normal((self.chunk, self.width)).tolist()
            self.i = 0
        row = self.buf[self.i]
        self.i += 1
        return row


def run(p: FlightParams) -> FlightData:
    """Simulate one flight and return every sensor sample (the fast path, no MAVLink)."""
    for f in p.faults:
        if f.kind not in Fault.KINDS:
            raise ValueError(f"unknown fault kind {f.kind!r}; known: {', '.join(Fault.KINDS)}")
        if f.kind == "clog" and f.mode not in ("trapped", "frozen"):
            raise ValueError(f"clog mode must be 'trapped' or 'frozen', got {f.mode!r}")
    if p.duration_s <= 0 or p.wind_speed < 0:
        raise ValueError("duration_s must be > 0 and wind_speed >= 0")
    seeds = np.random.SeedSequence(p.seed).spawn(9)
    rng_af, rng_turb, rng_pitot, rng_baro, rng_imu, rng_att, rng_gps, rng_misc, _ = (
        np.random.default_rng(s) for s in seeds)
    af = p.airframe.varied(rng_af, p.airframe_spread) if p.airframe_spread > 0 else p.airframe
    pat, rates, sen = p.pattern, p.rates, p.sensors
    dt = 1.0 / rates.sim_rate_hz
    nsteps = int(round(p.duration_s * rates.sim_rate_hz))
    dec = {name: rates.decimation(name) for name in
           ("vfr_hud", "attitude", "highres_imu", "gps", "global_position", "rpm",
            "scaled_pressure", "heartbeat", "wind")}

    h_field = pat.field_elevation_m
    h_pat = h_field + pat.alt_agl_m
    v_cmd = pat.airspeed_cmd
    rho_pat = isa_density(h_pat)
    tr = trim(af, v_cmd * math.sqrt(RHO0 / rho_pat), rho_pat)
    for _ in range(3):  # trim where the pitot (a cos(alpha) IAS, eq. 6) reads the command
        tr = trim(af, v_cmd * math.sqrt(RHO0 / rho_pat) / (af.pitot_cal * math.cos(tr.alpha)),
                  rho_pat)

    # wind and turbulence
    wn = p.wind_speed * math.cos(p.wind_dir_to)
    we = p.wind_speed * math.sin(p.wind_dir_to)
    sig_h, sig_v, len_h, len_v = turbulence_intensity(p.turbulence, pat.alt_agl_m)
    turb = _Noise(rng_turb, 3)
    gu = gv = gw = 0.0
    if sig_h > 0:
        gu, gv, gw = (x * s for x, s in zip(turb.next(), (sig_h, sig_h, sig_v), strict=True))
    pitot_noise = _Noise(rng_pitot, 2)
    baro_noise = _Noise(rng_baro, 1)

    # pattern corners (clockwise)
    corners = []
    cn = ce = 0.0
    for i in range(4):
        corners.append((cn, ce))
        c = pat.first_leg_course + i * math.pi / 2
        cn += pat.leg_length_m * math.cos(c)
        ce += pat.leg_length_m * math.sin(c)
    leg = 0

    # state
    chi0 = pat.first_leg_course
    pn = pe = 0.0
    if p.takeoff:
        h = h_field
        v_along = 0.0
        vn = ve = vd = 0.0
        alpha = 0.03
        mu = 0.0
        n_eng = af.n_idle
        on_ground = True
        throttle = 0.0
        integ = 0.0
    else:
        h = h_pat
        # ground velocity = air velocity + wind (trimmed, wings level, along the first leg
        # in air heading; the guidance removes the crab transient)
        vn = tr.tas * math.cos(chi0) + wn
        ve = tr.tas * math.sin(chi0) + we
        vd = 0.0
        v_along = 0.0
        alpha = tr.alpha
        mu = 0.0
        n_eng = tr.engine_speed
        on_ground = False
        throttle = tr.throttle
        integ = 0.0
    rotate = False
    airborne_t = -1.0
    pitot = _PitotFaults(p.faults)
    thrust_faults = [f for f in p.faults if f.kind == "thrust_loss"]
    gps_faults = [f for f in p.faults if f.kind == "gps_step"]

    # autopilot gains
    kp_v, ki_v = 0.06, 0.015
    k_h, gamma_max = 0.25, math.radians(8.0)
    k_gamma = 1.2
    k_chi, k_ct, chi_inf = 0.35, 0.004, math.radians(60.0)
    tan_bank = math.tan(pat.bank_max)
    tau_ap = 1.0  # autopilot airspeed filter [s]
    v_ap = 0.0 if p.takeoff else v_cmd

    # sample buffers
    # compact float64 buffers (8 bytes a value) so hour-long flights stay small in memory
    rec: dict[str, array] = {name: array("d") for name in dec}
    truth_rec = array("d")
    gps_hist: list[tuple[float, float, float, float, float, float]] = []
    gps_lag = int(round(sen.gps_latency_s / dt))
    prev_euler: tuple[float, float, float] | None = None
    realised: dict[int, float] = {}
    crash_t: float | None = None
    fault_index = {id(f): k for k, f in enumerate(p.faults)}
    pitot_fault_ids = [fault_index[id(f)] for f in pitot.faults]

    for k in range(nsteps):
        t = k * dt
        # --- wind at the aircraft: mean + turbulence in the air-path frame ---
        vae0, van0 = ve - we, vn - wn
        vh0 = math.hypot(van0, vae0)
        if on_ground or vh0 < 1.0:
            chi_ref = chi0
        else:
            chi_ref = math.atan2(vae0, van0)
        if sig_h > 0:
            vs = max(vh0, 5.0)
            e1 = turb.next()
            ph_h = math.exp(-vs * dt / len_h)
            ph_v = math.exp(-vs * dt / len_v)
            gu = ph_h * gu + sig_h * math.sqrt(1 - ph_h * ph_h) * e1[0]
            gv = ph_h * gv + sig_h * math.sqrt(1 - ph_h * ph_h) * e1[1]
            gw = ph_v * gw + sig_v * math.sqrt(1 - ph_v * ph_v) * e1[2]
        gscale = 1.0 if not on_ground else 0.3
        c_ref, s_ref = math.cos(chi_ref), math.sin(chi_ref)
        w_n = wn + gscale * (gu * c_ref - gv * s_ref)
        w_e = we + gscale * (gu * s_ref + gv * c_ref)
        w_d = gscale * gw if not on_ground else 0.0

        rho = isa_density(h)
        p_static = _isa_pressure(h)
        temp = T0 - _LAPSE * h

        # --- air data ---
        if on_ground:
            v_rel = v_along - (w_n * math.cos(chi0) + w_e * math.sin(chi0))
            va = max(v_rel, 0.0)
            chi_a, gam_a = chi0, 0.0
        else:
            van, vae, vad = vn - w_n, ve - w_e, vd - w_d
            vh = math.hypot(van, vae)
            va = math.sqrt(vh * vh + vad * vad)
            chi_a = math.atan2(vae, van)
            gam_a = math.atan2(-vad, vh)
        ias_true = va * math.sqrt(rho / RHO0)
        clean = af.pitot_cal * math.cos(alpha) * ias_true
        faulty, blocked = pitot.apply(t, clean, p_static, dt)
        for fk in pitot_fault_ids:
            f = p.faults[fk]
            if t >= f.t_start:
                realised[fk] = max(realised.get(fk, 0.0), abs(faulty - clean))
        pn_ = pitot_noise.next()
        reading = faulty if blocked else faulty + sen.pitot_flow_noise * pn_[0]
        dp = 0.5 * RHO0 * reading * abs(reading) + sen.pitot_dp_noise * pn_[1]
        dp = round(dp / sen.pitot_dp_lsb) * sen.pitot_dp_lsb
        v_pitot = math.copysign(math.sqrt(2.0 * abs(dp) / RHO0), dp)
        v_pitot_ias = max(v_pitot, 0.0)
        v_ap += (v_pitot_ias - v_ap) * dt / tau_ap
        h_baro = h + sen.baro_alt_noise * baro_noise.next()[0]

        # --- autopilot ---
        leg_alt = h_pat + pat.leg_alt_offsets_m[leg % 4]
        if on_ground or (airborne_t >= 0 and h < h_field + 30.0 and t - airborne_t < 60.0):
            throttle = 1.0
            integ = 0.0
        else:
            e_v = v_cmd - v_ap
            integ_new = integ + e_v * dt
            thr = tr.throttle + kp_v * e_v + ki_v * integ_new
            if 0.0 < thr < 1.0 or (thr >= 1.0 and e_v < 0) or (thr <= 0.0 and e_v > 0):
                integ = integ_new
            throttle = min(max(tr.throttle + kp_v * e_v + ki_v * integ, 0.0), 1.0)
        q_dyn = 0.5 * rho * va * va
        if on_ground:
            if v_pitot_ias >= 0.75 * v_cmd:
                rotate = True
            alpha_cmd = 0.16 if rotate else 0.03
            mu_cmd = 0.0
        else:
            climb_cmd = k_h * (leg_alt - h_baro)
            gamma_cmd = max(-gamma_max, min(gamma_max, math.asin(
                max(-0.99, min(0.99, climb_cmd / max(va, 10.0))))))
            nz = math.cos(gam_a) / math.cos(mu) + va / G0 * k_gamma * (gamma_cmd - gam_a)
            cl_cmd = nz * af.mass * G0 / max(q_dyn * af.wing_area, 1.0)
            alpha_cmd = max(-0.1, min(af.alpha_max, (cl_cmd - af.cl0) / af.cl_alpha))
            # lateral guidance: cross-track, course, bank
            c0 = corners[leg % 4]
            c1 = corners[(leg + 1) % 4]
            dn, de = c1[0] - c0[0], c1[1] - c0[1]
            ll = math.hypot(dn, de)
            dn, de = dn / ll, de / ll
            along = (pn - c0[0]) * dn + (pe - c0[1]) * de
            xtrack = -(pn - c0[0]) * de + (pe - c0[1]) * dn
            vg = math.hypot(vn, ve)
            if along >= ll - vg * vg / (G0 * tan_bank) - vg * af.tau_bank:
                leg += 1
            chi_leg = math.atan2(de, dn)
            chi_c = chi_leg - chi_inf * (2.0 / math.pi) * math.atan(k_ct * xtrack)
            chi_g = math.atan2(ve, vn)
            mu_cmd = math.atan(vg * k_chi * _wrap(chi_c - chi_g) / G0)
            mu_cmd = max(-pat.bank_max, min(pat.bank_max, mu_cmd))

        # --- forces ---
        n_ss = af.n_idle + (af.n_max - af.n_idle) * throttle
        thrust = af.thrust(rho, n_eng, va)
        for f in thrust_faults:
            if t >= f.t_start and (f.t_end is None or t < f.t_end):
                thrust *= 1.0 - f.magnitude
        cl = af.lift_coefficient(alpha)
        lift = q_dyn * af.wing_area * cl
        drag = af.drag(rho, va, cl)
        ca, sa = math.cos(alpha), math.sin(alpha)
        cg, sg = math.cos(gam_a), math.sin(gam_a)
        cc, sc = math.cos(chi_a), math.sin(chi_a)
        cm, sm = math.cos(mu), math.sin(mu)
        ex = (cg * cc, cg * sc, -sg)
        ey0 = (-sc, cc, 0.0)
        ez0 = (sg * cc, sg * sc, cg)
        ey = (cm * ey0[0] + sm * ez0[0], cm * ey0[1] + sm * ez0[1], sm * ez0[2])
        ez = (-sm * ey0[0] + cm * ez0[0], -sm * ey0[1] + cm * ez0[1], cm * ez0[2])
        bx = (ca * ex[0] - sa * ez[0], ca * ex[1] - sa * ez[1], ca * ex[2] - sa * ez[2])
        bz = (sa * ex[0] + ca * ez[0], sa * ex[1] + ca * ez[1], sa * ex[2] + ca * ez[2])
        by = ey
        m = af.mass
        if on_ground:
            normal = max(m * G0 - lift, 0.0)
            fric = af.rolling_friction * normal * (1.0 if v_along > 0.1 else 0.0)
            a_along = (thrust * ca - drag - fric) / m
            if v_along <= 0.0 and a_along < 0.0:
                a_along = 0.0
            fx = (a_along * cc, a_along * sc, -(lift + normal) / m)
            acc = (fx[0], fx[1], 0.0)
        else:
            fx = ((thrust * bx[0] - drag * ex[0] - lift * ez[0]) / m,
                  (thrust * bx[1] - drag * ex[1] - lift * ez[1]) / m,
                  (thrust * bx[2] - drag * ex[2] - lift * ez[2]) / m)
            acc = (fx[0], fx[1], fx[2] + G0)
        # attitude and body rates
        theta = -math.asin(max(-1.0, min(1.0, bx[2])))
        psi = math.atan2(bx[1], bx[0])
        phi = math.atan2(by[2], bz[2])
        if prev_euler is None:
            dphi = dth = dpsi = 0.0
        else:
            dphi = _wrap(phi - prev_euler[0]) / dt
            dth = (theta - prev_euler[1]) / dt
            dpsi = _wrap(psi - prev_euler[2]) / dt
        prev_euler = (phi, theta, psi)
        sphi, cphi = math.sin(phi), math.cos(phi)
        sth, cth = math.sin(theta), math.cos(theta)
        rate_p = dphi - dpsi * sth
        rate_q = dth * cphi + dpsi * cth * sphi
        rate_r = -dth * sphi + dpsi * cth * cphi
        f_b = (fx[0] * bx[0] + fx[1] * bx[1] + fx[2] * bx[2],
               fx[0] * by[0] + fx[1] * by[1] + fx[2] * by[2],
               fx[0] * bz[0] + fx[1] * bz[1] + fx[2] * bz[2])

        # --- GPS history (true ground velocity and position) ---
        if on_ground:
            gvn, gve = v_along * math.cos(chi0), v_along * math.sin(chi0)
        else:
            gvn, gve = vn, ve
        gps_hist.append((pn, pe, h, gvn, gve, vd))
        if len(gps_hist) > gps_lag + 1:
            gps_hist.pop(0)

        # --- sampling ---
        if k % dec["vfr_hud"] == 0:
            vg_true = math.hypot(gvn, gve)
            rec["vfr_hud"].extend((t, v_pitot_ias, vg_true, psi, throttle, h_baro, -vd))
            if p.record_truth:
                truth_rec.extend((t, va, ias_true, clean, faulty, w_n, w_e, w_d, gvn, gve, vd,
                                  h, n_eng, thrust, drag, alpha, mu, rho, float(on_ground)))
        if k % dec["attitude"] == 0:
            rec["attitude"].extend((t, phi, theta, psi, rate_p, rate_q, rate_r))
        if k % dec["highres_imu"] == 0:
            rec["highres_imu"].extend((t, f_b[0], f_b[1], f_b[2], rate_p, rate_q, rate_r,
                                       p_static, temp))
        if k % dec["gps"] == 0 or k % dec["global_position"] == 0:
            g = gps_hist[0]
            gb = 0.0
            for f in gps_faults:
                if t >= f.t_start and (f.t_end is None or t < f.t_end):
                    gb += f.magnitude
            if k % dec["gps"] == 0:
                rec["gps"].extend((t,) + g + (gb,))
            if k % dec["global_position"] == 0:
                rec["global_position"].extend((t,) + g + (gb, psi))
        if k % dec["rpm"] == 0:
            rec["rpm"].extend((t, n_eng))
        if k % dec["scaled_pressure"] == 0:
            rec["scaled_pressure"].extend((t, p_static, dp, temp))
        if k % dec["heartbeat"] == 0:
            rec["heartbeat"].extend((t,))
        if k % dec["wind"] == 0:
            rec["wind"].extend((t,))

        # --- integrate (explicit Euler) ---
        n_eng += (n_ss - n_eng) * dt / af.tau_engine
        mu += (mu_cmd - mu) * dt / af.tau_bank
        alpha += (alpha_cmd - alpha) * dt / af.tau_alpha
        if on_ground:
            v_along += a_along * dt
            pn += v_along * math.cos(chi0) * dt
            pe += v_along * math.sin(chi0) * dt
            if rotate and lift > m * G0:
                on_ground = False
                airborne_t = t
                vn = v_along * math.cos(chi0)
                ve = v_along * math.sin(chi0)
                vd = 0.0
        else:
            vn += acc[0] * dt
            ve += acc[1] * dt
            vd += acc[2] * dt
            pn += vn * dt
            pe += ve * dt
            h -= vd * dt
            if h < h_field:  # loss of the aircraft: the log ends here
                crash_t = t
                break

    streams = _sensor_streams(p, af, rec, rngs=(rng_imu, rng_att, rng_gps, rng_misc), wind=(
        p.wind_speed, p.wind_dir_to))
    truth: dict[str, np.ndarray] = {}
    if p.record_truth and truth_rec:
        arr = np.frombuffer(truth_rec, dtype=float).reshape(-1, len(TRUTH_FIELDS)).copy()
        names = TRUTH_FIELDS
        truth = {nm: arr[:, i] for i, nm in enumerate(names)}
    return FlightData(p, af, tr, streams, truth, _truth_faults(p, realised), crash_t)


def _ar1(rng: np.random.Generator, n: int, sigma: float, tau: float, dt: float) -> np.ndarray:
    """Stationary first-order Gauss-Markov sequence (std ``sigma``, time constant ``tau``)."""
    e = rng.standard_normal(n)
    if sigma == 0.0 or n == 0:
        return np.zeros(n)
    phi = math.exp(-dt / tau)
    y, _ = lfilter([sigma * math.sqrt(1 - phi * phi)], [1.0, -phi], e[1:],
                   zi=[phi * sigma * e[0]])
    return np.concatenate(([sigma * e[0]], y))


def _sensor_streams(p: FlightParams, af: Airframe, rec: dict[str, array],
                    rngs: tuple[np.random.Generator, ...],
                    wind: tuple[float, float]) -> dict[str, dict[str, np.ndarray]]:
    """Noise and quantisation of the sampled true values (vectorised)."""
    rng_imu, rng_att, rng_gps, rng_misc = rngs
    sen, pat, rates = p.sensors, p.pattern, p.rates
    out: dict[str, dict[str, np.ndarray]] = {}

    def arr(name: str, width: int) -> np.ndarray:
        return np.frombuffer(rec[name], dtype=float).reshape(-1, width).copy()

    a = arr("vfr_hud", 7)
    n = a.shape[0]
    out["vfr_hud"] = {"t": a[:, 0], "airspeed": a[:, 1],
                      "groundspeed": np.maximum(a[:, 2] + 0.05 * rng_misc.standard_normal(n), 0),
                      "heading": a[:, 3] % TWO_PI, "throttle": a[:, 4], "alt": a[:, 5],
                      "climb": a[:, 6] + 0.1 * rng_misc.standard_normal(n)}

    a = arr("attitude", 7)
    n = a.shape[0]
    dt_att = 1.0 / rates.attitude
    att = {"t": a[:, 0]}
    for i, k in enumerate(("roll", "pitch", "yaw")):
        att[k] = a[:, 1 + i] + _ar1(rng_att, n, sen.att_noise, 2.0, dt_att)
    att["yaw"] = (att["yaw"] + math.pi) % TWO_PI - math.pi
    for i, k in enumerate(("p", "q", "r")):
        att[k] = a[:, 4 + i] + sen.rate_noise * rng_att.standard_normal(n)
    out["attitude"] = att

    a = arr("highres_imu", 9)
    n = a.shape[0]
    acc_b = sen.accel_bias * rng_imu.standard_normal(3)
    gyr_b = sen.gyro_bias * rng_imu.standard_normal(3)
    imu = {"t": a[:, 0]}
    for i, k in enumerate(("ax", "ay", "az")):
        v = a[:, 1 + i] + acc_b[i] + sen.accel_noise * rng_imu.standard_normal(n)
        imu[k] = np.round(v / sen.accel_lsb) * sen.accel_lsb
    for i, k in enumerate(("p", "q", "r")):
        v = a[:, 4 + i] + gyr_b[i] + sen.gyro_noise * rng_imu.standard_normal(n)
        imu[k] = np.round(v / sen.gyro_lsb) * sen.gyro_lsb
    imu["press_abs"] = a[:, 7] + sen.press_noise * rng_imu.standard_normal(n)
    imu["temperature"] = a[:, 8]
    out["highres_imu"] = imu

    lat0 = math.radians(pat.home_lat)
    m_per_deg_lat = 111_132.0
    m_per_deg_lon = 111_320.0 * math.cos(lat0)

    def gps_block(name: str, rate: float, width: int) -> dict[str, np.ndarray]:
        a = arr(name, width)
        n = a.shape[0]
        dtg = 1.0 / rate
        vn = a[:, 4] + _ar1(rng_gps, n, sen.gps_vel_gm, sen.gps_vel_tau, dtg) \
            + sen.gps_vel_white * rng_gps.standard_normal(n)
        ve = a[:, 5] + _ar1(rng_gps, n, sen.gps_vel_gm, sen.gps_vel_tau, dtg) \
            + sen.gps_vel_white * rng_gps.standard_normal(n)
        vd = a[:, 6] + _ar1(rng_gps, n, sen.gps_vel_gm, sen.gps_vel_tau, dtg) \
            + sen.gps_vel_white * rng_gps.standard_normal(n)
        gs = np.hypot(vn, ve)
        course = np.arctan2(ve, vn)
        bias = a[:, 7]
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(gs > 1e-6, np.maximum(gs + bias, 0.0) / np.maximum(gs, 1e-6), 1.0)
        vn, ve, gs = vn * scale, ve * scale, np.maximum(gs + bias, 0.0)
        pn = a[:, 1] + _ar1(rng_gps, n, sen.gps_pos_gm, sen.gps_pos_tau, dtg)
        pe = a[:, 2] + _ar1(rng_gps, n, sen.gps_pos_gm, sen.gps_pos_tau, dtg)
        alt = a[:, 3] + _ar1(rng_gps, n, sen.gps_alt_gm, sen.gps_pos_tau, dtg)
        return {"t": a[:, 0], "lat": pat.home_lat + pn / m_per_deg_lat,
                "lon": pat.home_lon + pe / m_per_deg_lon, "alt": alt,
                "rel_alt": alt - pat.field_elevation_m, "vn": vn, "ve": ve, "vd": vd,
                "groundspeed": gs, "course": course % TWO_PI,
                "yaw": (a[:, 8] % TWO_PI) if width > 8 else np.zeros(n)}

    g = gps_block("gps", rates.gps, 8)
    out["gps"] = {k: g[k] for k in ("t", "lat", "lon", "alt", "groundspeed", "course")}
    gp = gps_block("global_position", rates.global_position, 9)
    out["global_position"] = {k: gp[k] for k in ("t", "lat", "lon", "alt", "rel_alt", "vn", "ve",
                                                 "vd", "yaw")}

    a = arr("rpm", 2)
    out["rpm"] = {"t": a[:, 0],
                  "engine_speed": a[:, 1] + sen.rpm_noise / 60.0
                  * rng_misc.standard_normal(a.shape[0])}

    a = arr("scaled_pressure", 4)
    n = a.shape[0]
    out["scaled_pressure"] = {"t": a[:, 0],
                              "press_abs": a[:, 1] + sen.press_noise * rng_misc.standard_normal(n),
                              "press_diff": a[:, 2], "temperature": a[:, 3]}

    a = arr("heartbeat", 1)
    out["heartbeat"] = {"t": a[:, 0]}
    a = arr("wind", 1)
    n = a.shape[0]
    wn = wind[0] * math.cos(wind[1]) + sen.wind_est_noise * rng_misc.standard_normal(n)
    we = wind[0] * math.sin(wind[1]) + sen.wind_est_noise * rng_misc.standard_normal(n)
    out["wind"] = {"t": a[:, 0], "speed": np.hypot(wn, we),
                   "dir_to": np.arctan2(we, wn) % TWO_PI}
    return out


# ----------------------------------------------------------------------------
# MAVLink path
# ----------------------------------------------------------------------------


def emit(data: FlightData, em: MavEmitter) -> None:
    """Pack every sample of ``data`` with ``em`` in chronological record order."""
    s = data.streams
    off = data.params.boot_offset_s
    for t_rec, name, i in data.records():
        tu = T0_UNIX + t_rec
        d = s[name]
        tb = float(d["t"][i]) + off
        if name == "heartbeat":
            em.heartbeat(tu)
        elif name == "wind":
            em.wind(tu, float(d["speed"][i]), float(d["dir_to"][i]))
        elif name == "attitude":
            em.attitude(tu, tb, float(d["roll"][i]), float(d["pitch"][i]), float(d["yaw"][i]),
                        float(d["p"][i]), float(d["q"][i]), float(d["r"][i]))
        elif name == "highres_imu":
            em.highres_imu(tu, tb, float(d["ax"][i]), float(d["ay"][i]), float(d["az"][i]),
                           float(d["p"][i]), float(d["q"][i]), float(d["r"][i]),
                           float(d["press_abs"][i]), float(d["temperature"][i]))
        elif name == "vfr_hud":
            em.vfr_hud(tu, float(d["airspeed"][i]), float(d["groundspeed"][i]),
                       float(d["heading"][i]), float(d["throttle"][i]), float(d["alt"][i]),
                       float(d["climb"][i]))
        elif name == "gps":
            em.gps_raw_int(tu, tb, float(d["lat"][i]), float(d["lon"][i]), float(d["alt"][i]),
                           float(d["groundspeed"][i]), float(d["course"][i]))
        elif name == "global_position":
            em.global_position_int(tu, tb, float(d["lat"][i]), float(d["lon"][i]),
                                   float(d["alt"][i]), float(d["rel_alt"][i]), float(d["vn"][i]),
                                   float(d["ve"][i]), float(d["vd"][i]), float(d["yaw"][i]))
        elif name == "rpm":
            em.rpm(tu, float(d["engine_speed"][i]))
        elif name == "scaled_pressure":
            em.scaled_pressure(tu, tb, float(d["press_abs"][i]), float(d["press_diff"][i]),
                               float(d["temperature"][i]))


def fly(params: FlightParams, emitter: MavEmitter) -> list[TruthFault]:
    """Simulate ``params``, write its telemetry through ``emitter``, return the truth."""
    data = run(params)
    emit(data, emitter)
    return data.faults


# ----------------------------------------------------------------------------
# scenarios
# ----------------------------------------------------------------------------

def scenario_params(name: str, seed: int = 1) -> FlightParams:
    """The FlightParams of the registered scenario ``name`` for ``seed``."""
    base = FlightParams(seed=seed, duration_s=300.0)
    fault_t = 150.0
    if name == "banshee_nominal":
        return replace(base, duration_s=240.0)
    if name == "banshee_step":
        return replace(base, faults=(Fault("step", fault_t, 8.0, detect_within_s=15.0),))
    if name == "banshee_ramp":
        return replace(base, faults=(Fault("ramp", fault_t, 10.0, rate=0.5,
                                           detect_within_s=40.0),))
    if name == "banshee_clog":
        pat = replace(base.pattern, leg_alt_offsets_m=(0.0, 0.0, 0.0, 60.0))
        return replace(base, pattern=pat, faults=(Fault("clog", 140.0, 0.0, mode="trapped",
                                                        detect_within_s=90.0),))
    if name == "banshee_clog_frozen":
        return replace(base, duration_s=240.0, faults=(Fault("clog", fault_t, 0.0, mode="frozen",
                                                             detect_within_s=40.0),))
    if name == "banshee_gradual_clog":
        return replace(base, faults=(Fault("gradual_clog", fault_t, 0.3, rise_s=60.0,
                                           detect_within_s=80.0),))
    if name == "banshee_leak":
        return replace(base, duration_s=330.0, faults=(
            Fault("leak", 120.0, 0.25, rise_s=180.0, detect_within_s=150.0),))
    if name == "banshee_icing_recovery":
        return replace(base, faults=(Fault("icing", 130.0, 0.35, rise_s=40.0, hold_s=30.0,
                                           melt_s=50.0, detect_within_s=45.0),))
    if name == "banshee_takeoff_blocked":
        pat = replace(base.pattern, first_leg_course=p_dir_from_wind(base.wind_dir_to))
        return replace(base, takeoff=True, pattern=pat, faults=(
            Fault("blocked", 0.0, 0.2, detect_within_s=120.0),))
    if name == "banshee_gps_fault":
        return replace(base, faults=(Fault("gps_step", fault_t, 6.0, detect_within_s=20.0),))
    if name == "banshee_propulsion_fault":
        return replace(base, faults=(Fault("thrust_loss", fault_t, 0.3, detect_within_s=30.0),))
    raise KeyError(name)


def p_dir_from_wind(dir_to: float) -> float:
    """Runway heading into the wind (take off against it)."""
    return (dir_to + math.pi) % TWO_PI


SCENARIO_DOCS = {
    "banshee_nominal": "Banshee square pattern, 6 m/s wind, light turbulence, no fault (4 min)",
    "banshee_step": "pitot step +8 m/s at 150 s (eq. 45)",
    "banshee_ramp": "pitot ramp 0.5 m/s^2 to +10 m/s from 150 s (eq. 46)",
    "banshee_clog": "pitot clog at 140 s, trapped total pressure; 60 m climb on leg 4",
    "banshee_clog_frozen": "pitot reading frozen at 150 s; the autopilot idles the engine "
                           "and the aircraft slows to the stall",
    "banshee_gradual_clog": "gradual clog from 150 s: reading 30 % low within 60 s (Fig. 12)",
    "banshee_leak": "pitot leak from 120 s: reading low by a factor growing to 25 % over 180 s",
    "banshee_icing_recovery": "pitot icing from 130 s to 35 % low, holds 30 s, melts by 250 s",
    "banshee_takeoff_blocked": "take-off roll and climb with a pitot 20 % blocked from the start",
    "banshee_gps_fault": "GPS ground-speed bias +6 m/s from 150 s",
    "banshee_propulsion_fault": "30 % thrust loss (prop damage) from 150 s, engine speed normal",
}


def _register(name: str) -> None:
    def fn(factory: EmitterFactory, seed: int) -> list[TruthFault]:
        p = scenario_params(name, seed)
        return fly(p, factory(p.sysid))

    fn.__name__ = name
    scenario(name, SCENARIO_DOCS[name])(fn)


for _name in SCENARIO_DOCS:
    _register(_name)

