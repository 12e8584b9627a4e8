"""Air-data kinematic simulator for the ``airdata`` pipeline (Lu et al., ATS-UKF).

The paper (lu-ats-ukf-air-data-fdd.txt, section II) diagnoses airspeed, angle of
attack and sideslip sensor faults with the aircraft *kinematic* model

    x   = [V alpha beta phi theta psi]                     (3)
    u_m = [A_x A_y A_z p q r] + w                          (4)  IMU inputs
    y   = [V_m alpha_m beta_m phi_m theta_m psi_m]         (5)
    xdot = f(x, u_m) + G(x) w                              (1), (12)-(17)
    y    = x + F f + v                                     (19)-(25)

with V the true airspeed [m/s], alpha/beta the angles of attack and sideslip,
phi/theta/psi the Euler angles, A the specific force in body FRD axes
[m/s^2] (about -g on z in level flight), p/q/r the body rates, w the IMU noise,
v the measurement noise and f = [f_V f_alpha f_beta] the air-data faults.

How the truth is generated (exact by construction)
--------------------------------------------------
The simulator does not model aerodynamics. It chooses smooth histories of the
body rates p, q, r and of Vdot, alphadot, betadot (first-order regulators plus
smoothed 3-2-1-1 inputs on aileron-, elevator- and rudder-like channels),
integrates them (RK4 on the 100 Hz grid) together with the Euler-angle
kinematics (15)-(17), and then *solves* (12)-(14) for the specific force. Those
three equations are linear in A. Writing a = A + g_b with the gravity vector in
body axes g_b = g [-sin(theta), sin(phi) cos(theta), cos(phi) cos(theta)],
(12)-(14) (with the erratum of DESIGN.md for (13)) read d = M a with::

    d_V = Vdot                                                   = e_V . a   (12)
    d_a = V cos(beta) (alphadot - q + (p ca + r sa) tan(beta))   = e_a . a   (13)
    d_b = V (betadot - p sa + r ca)                              = e_b . a   (14)

(ca = cos(alpha), sb = sin(beta), ...) and the rows e_V = [ca cb, sb, sa cb],
e_a = [-sa, 0, ca], e_b = [-ca sb, cb, -sa sb] of M, the body-to-wind rotation.
M is orthonormal, so a = M^T d and A = M^T d - g_b (``specific_force``). The IMU inputs therefore make the model
(12)-(17) exact at every instant: integrating it from the noise-free IMU inputs
reproduces the true state up to the integrator's error (tested).

Wind: a constant wind in NED axes leaves (12)-(14) exact (it only shifts the
ground velocity). Turbulence (optional, for long flights) is a gust velocity
w_g(t) in NED axes, an exponentially correlated (first-order Gauss-Markov,
Dryden-like) process per axis with standard deviation ``turbulence_sigma`` and
time constant L/V. The IMU senses the inertial motion only, so the air data the
vanes and pitot see are those of u_air = u_kin - C_bn w_g: the kinematic model
is then *not* exact, which is the disturbance the paper calls "changing wind".

Measurements (19)-(24), or the "real-life" boom model (68)-(70)::

    V_m     = V + f_V + v_V
    alpha_m = C_a0 + (1 + C_up) alpha + x_a q / V + f_alpha + v_alpha     (69)
    beta_m  = C_b0 + (1 + C_si) beta - x_b r / V + z_b p / V + f_beta + v_beta   (70)

(the simple model is C_a0 = C_b0 = C_up = C_si = x_a = x_b = z_b = 0).
Noise levels default to the paper's (section III A, after eq. 50): sigma_w = 0.001
m/s^2 on A, 1.8e-5 rad/s on p q r, sigma_v = 0.1 m/s on V, 0.0018 rad on alpha,
beta, phi, theta, psi, each added as a discrete white sequence per 100 Hz sample.

Faults (Table 1, Table 2 and generic): ``SensorFault`` with kind ``bias``
(f = m), ``drift`` (f = m (t - t_start), m the rate) or ``oscillatory``
(f = m sin(2 pi f_hz (t - t_start) + phase)), active for t_start <= t < t_end.
The paper writes the drift as "0.01 t" with the unit of a rate; read literally
(0.01 * t at t = 30 s) it would step to 0.3 rad at onset, which is a bias, not a
drift, so the fault grows from zero at t_start. For the paper's oscillations
(sin(pi t), t_start a multiple of 2 s) the phase referenced to t_start equals the
one referenced to t = 0.

Messages (``fly``), per 100 Hz tick in this order: [HEARTBEAT at 1 Hz],
[GPS_RAW_INT at 5 Hz], [GLOBAL_POSITION_INT at 10 Hz], HIGHRES_IMU (A_m, gyro),
ATTITUDE (phi_m theta_m psi_m, rates = the gyro sample), AOA_SSA (alpha_m,
beta_m), VFR_HUD (airspeed = V_m, true airspeed). VFR_HUD is last, so a pipeline
triggered on ``airspeed`` sees the complete tick. Record time is
``T0_UNIX + t``; the boot clock is ``boot_offset_s + t``; yaw is wrapped to
[-pi, pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.signal import lfilter

from ..atmosphere import G0, LAPSE, P0, R_AIR, RHO0, T0
from ..telemetry.encode import MavEmitter
from . import T0_UNIX, EmitterFactory, TruthFault, scenario

Channel = Literal["aileron", "elevator", "rudder"]
Sensor = Literal["airspeed", "aoa", "ssa"]
FaultKind = Literal["bias", "drift", "oscillatory"]

#: sensor -> (TruthFault.fault, column of y / f, units of the fault value)
SENSORS: dict[str, tuple[str, int, str]] = {
    "airspeed": ("airspeed_sensor", 0, "m/s"),
    "aoa": ("aoa_sensor", 1, "rad"),
    "ssa": ("sideslip_sensor", 2, "rad"),
}

EARTH_RADIUS = 6_371_000.0  # m, spherical Earth for lat/lon (position is only for display)


# --------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class Manoeuvre:
    """A 3-2-1-1 input on one control channel starting at ``t_start``.

    The 3-2-1-1 is +1 for 3*unit_s, -1 for 2*unit_s, +1 for unit_s, -1 for unit_s
    (7 unit_s in all; the paper's aileron input 10 s < t < 17 s has unit_s = 1).
    Each switch is smoothed over ``edge_s`` (half-sine), so the generated rates are
    continuous. ``amplitude`` scales the channel's response (see ``FlightParams``):
    aileron -> roll rate p [rad/s], elevator -> pitch rate [rad/s] (with
    alpha following), rudder -> sideslip rate [rad/s] (with opposing yaw rate).
    """

    channel: Channel
    t_start: float
    amplitude: float = 1.0
    unit_s: float = 1.0
    edge_s: float = 0.5

    def __post_init__(self) -> None:
        if not (self.unit_s > 0 and 0 < self.edge_s <= self.unit_s):
            raise ValueError(f"3-2-1-1 needs unit_s > 0 and 0 < edge_s <= unit_s: {self}")

    def signal(self, t: np.ndarray) -> np.ndarray:
        """The smoothed unit 3-2-1-1 (times ``amplitude``) at times ``t``."""
        u = self.unit_s
        tau = np.asarray(t, dtype=float) - self.t_start
        out = np.zeros_like(tau)
        for t_switch, jump in ((0.0, 1.0), (3 * u, -2.0), (5 * u, 2.0), (6 * u, -2.0),
                               (7 * u, 1.0)):
            out += jump * _smooth_step((tau - t_switch) / self.edge_s)
        return self.amplitude * out


def _smooth_step(z: np.ndarray) -> np.ndarray:
    """0 for z < -1/2, 1 for z > 1/2, half-sine in between (C1)."""
    zc = np.clip(z, -0.5, 0.5)
    return 0.5 * (1.0 + np.sin(np.pi * zc))


def periodic_manoeuvres(duration_s: float, period_s: float = 60.0, first_s: float = 10.0,
                        amplitudes: dict[str, float] | None = None,
                        ) -> tuple[Manoeuvre, ...]:
    """Aileron, elevator and rudder 3-2-1-1s in turn, one every ``period_s``."""
    amps = {"aileron": 1.0, "elevator": 1.0, "rudder": 1.0} | (amplitudes or {})
    chans: tuple[Channel, ...] = ("aileron", "elevator", "rudder")
    out = []
    k = 0
    t = first_s
    while t + 8.0 < duration_s:
        ch = chans[k % 3]
        out.append(Manoeuvre(ch, t, amps[ch]))
        k += 1
        t += period_s
    return tuple(out)


# --------------------------------------------------------------------------- faults
@dataclass(frozen=True)
class SensorFault:
    """An additive air-data sensor fault f_V, f_alpha or f_beta of (19)-(21).

    ``magnitude`` is the bias [m/s or rad], the drift rate [m/s^2 or rad/s], or
    the oscillation amplitude [m/s or rad] (signed: the paper's
    -2 pi sin(pi t)/180 is magnitude -2 pi/180, freq_hz 0.5).
    """

    sensor: Sensor
    kind: FaultKind
    t_start: float
    t_end: float | None
    magnitude: float
    freq_hz: float = 0.5
    phase: float = 0.0
    detect_within_s: float | None = None

    def value(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        tau = t - self.t_start
        on = tau >= 0.0
        if self.t_end is not None:
            on &= t < self.t_end
        if self.kind == "bias":
            f = np.full_like(t, self.magnitude)
        elif self.kind == "drift":
            f = self.magnitude * tau
        elif self.kind == "oscillatory":
            f = self.magnitude * np.sin(2 * np.pi * self.freq_hz * tau + self.phase)
        else:
            raise ValueError(f"unknown fault kind {self.kind!r}")
        return np.where(on, f, 0.0)

    @property
    def units(self) -> str:
        base = SENSORS[self.sensor][2]
        if self.kind != "drift":
            return base
        return "m/s^2" if base == "m/s" else base + "/s"

    def truth(self, sysid: int = 1) -> TruthFault:
        fault, _, _ = SENSORS[self.sensor]
        params: dict[str, float | str] = {}
        if self.kind == "drift":
            params = {"form": "magnitude*(t - t_start)"}
        elif self.kind == "oscillatory":
            params = {"form": "magnitude*sin(2*pi*freq_hz*(t - t_start) + phase)",
                      "freq_hz": self.freq_hz, "phase": self.phase}
        return TruthFault(sysid=sysid, pipeline="airdata", fault=fault, kind=self.kind,
                          t_start=self.t_start, t_end=self.t_end, magnitude=self.magnitude,
                          units=self.units, sensor=self.sensor,
                          detect_within_s=self.detect_within_s, params=params)


#: expected detection delay per fault kind [s]: the paper detects biases and
#: oscillations "instantaneously" and drifts with a delay (Figs. 3c, 5c); these
#: are the simulator's allowances, generous against a windowed variance test.
DETECT_WITHIN_S = {"bias": 2.0, "drift": 6.0, "oscillatory": 3.0}


def _fault(sensor: Sensor, kind: FaultKind, t0: float, t1: float, m: float) -> SensorFault:
    return SensorFault(sensor, kind, t0, t1, m, detect_within_s=DETECT_WITHIN_S[kind])


def table1_faults() -> tuple[SensorFault, ...]:
    """Table 1 (multiple faults, one at a time)."""
    return (
        _fault("airspeed", "bias", 10.0, 20.0, 2.0),
        _fault("aoa", "drift", 30.0, 40.0, 0.01),
        _fault("ssa", "oscillatory", 50.0, 60.0, -2 * math.pi / 180),
    )


def table2_faults() -> tuple[SensorFault, ...]:
    """Table 2 (simultaneous faults)."""
    return (
        _fault("airspeed", "oscillatory", 10.0, 20.0, 2.0),
        _fault("aoa", "drift", 10.0, 20.0, 0.01),
        _fault("ssa", "drift", 10.0, 20.0, -0.01),
        _fault("airspeed", "drift", 30.0, 40.0, -0.2),
        _fault("aoa", "bias", 30.0, 40.0, -2 * math.pi / 180),
        _fault("ssa", "oscillatory", 30.0, 40.0, -2 * math.pi / 180),
    )


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class VaneModel:
    """Boom/vane measurement model (68)-(70). Zeros give the simple model (19)-(21).

    The paper takes the values from Lu et al. [34], which are not printed in it;
    the defaults of ``REALLIFE_VANES`` are illustrative magnitudes for a nose boom.
    Signs: the local flow at a vane at body position (x_v, 0, z_v) is v + omega x r_v,
    so to first order it reads alpha - x_v q / V and beta + (x_v r - z_v p) / V; the
    paper's (69)-(70) match with x_alpha = x_beta = -x_v and z_beta = -z_v (the same
    convention as ``groundfdi.methods.airdata_model.VaneModel``).
    """

    c_alpha0: float = 0.0  # C_alpha0, vane offset [rad]
    c_up: float = 0.0  # C_up, upwash factor [-]
    x_alpha: float = 0.0  # x_alpha [m], = -x_v: a vane x_v ahead of the c.g. has x_alpha < 0
    c_beta0: float = 0.0  # C_beta0, vane offset [rad]
    c_si: float = 0.0  # C_si, sidewash factor [-]
    x_beta: float = 0.0  # x_beta [m], = -x_v
    z_beta: float = 0.0  # z_beta [m], = -z_v (vane z_v below the c.g.; paper: 0)


#: a nose boom 7 m ahead of the c.g., illustrative offsets and wash factors
REALLIFE_VANES = VaneModel(c_alpha0=0.01, c_up=0.15, x_alpha=-7.0,
                           c_beta0=0.005, c_si=0.05, x_beta=-7.0, z_beta=0.0)


@dataclass(frozen=True)
class FlightParams:
    """Everything a simulated flight depends on (with ``seed``, fully deterministic).

    Initial state defaults to the paper's (50): x0 = [90, 0.056, 0, 0, 0.0037, 0].
    """

    duration_s: float = 70.0
    seed: int = 1
    dt: float = 0.01  # s, sample period of the 100 Hz messages and the integrator
    # --- initial state (50) and place
    v0: float = 90.0  # m/s true airspeed
    alpha0: float = 0.056  # rad
    beta0: float = 0.0
    phi0: float = 0.0
    theta0: float = 0.0037
    psi0: float = 0.0
    alt0: float = 2000.0  # m AMSL
    lat0: float = 52.0  # deg
    lon0: float = 4.37  # deg
    g: float = G0  # m/s^2
    # --- regulators (first-order time constants of the kinematic generator)
    tau_v: float = 10.0  # s, V -> v_ref
    tau_alpha: float = 1.0  # s, alpha -> alpha0
    tau_beta: float = 1.5  # s, beta -> 0
    tau_theta: float = 3.0  # s, theta -> theta_ref
    tau_phi: float = 5.0  # s, phi -> phi_ref
    v_ref: float | None = None  # m/s, default v0
    # --- channel gains (per unit 3-2-1-1 amplitude)
    aileron_p: float = 0.1  # rad/s roll rate
    aileron_beta: float = -0.005  # rad/s sideslip rate (adverse yaw)
    elevator_q: float = 0.03  # rad/s pitch rate
    elevator_alpha: float = 0.7  # alphadot per pitch-rate input [-] (short-period-like)
    rudder_beta: float = 0.015  # rad/s sideslip rate
    rudder_r: float = 0.03  # rad/s yaw rate (opposing)
    manoeuvres: tuple[Manoeuvre, ...] = (Manoeuvre("aileron", 10.0),)
    # --- couplings that make the channels talk to each other
    energy_coupling: float = 0.5  # Vdot gets -k g (sin gamma - sin gamma0) [-]
    bank_lift: bool = True  # alpha_ref = alpha0 / cos(phi): lift for the load factor
    # --- guidance for long flights
    altitude_hold: bool = False  # False: theta_ref = theta0 (the paper's trim)
    tau_alt: float = 20.0  # s, altitude error -> flight-path angle
    gamma_max: float = 0.05  # rad
    heading_hold: bool = False  # racetrack of straight legs and 180 deg turns
    leg_s: float = 300.0  # s, straight leg
    turn_rate: float = math.radians(3.0)  # rad/s, heading-reference rate in a turn
    k_heading: float = 1.0  # rad of bank per rad of heading error
    bank_max: float = math.radians(25.0)
    # --- wind
    wind_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s, blowing towards
    turbulence_sigma: float = 0.0  # m/s per NED axis
    turbulence_length: float = 300.0  # m, correlation length L (time constant L/V)
    # --- noise (paper section III A, after eq. 50), per 100 Hz sample
    sigma_accel: float = 0.001  # m/s^2, sigma_wx = sigma_wy = sigma_wz
    sigma_gyro: float = 0.000018  # rad/s, sigma_wp = sigma_wq = sigma_wr
    sigma_airspeed: float = 0.1  # m/s, sigma_vV
    sigma_vane: float = 0.0018  # rad, sigma_valpha = sigma_vbeta
    sigma_attitude: float = 0.0018  # rad, sigma_vphi = sigma_vtheta = sigma_vpsi
    sigma_gps_vel: float = 0.1  # m/s (not from the paper)
    sigma_gps_pos: float = 1.0  # m (not from the paper)
    # --- sensors
    vanes: VaneModel = field(default_factory=VaneModel)
    faults: tuple[SensorFault, ...] = ()
    # --- telemetry
    sysid: int = 2  # configs/monitor.toml flies sysid 2 with the citation profile
    boot_offset_s: float = 30.0  # s, boot clock at the first record
    heartbeat_hz: float = 1.0
    gps_hz: float = 5.0
    global_position_hz: float = 10.0
    throttle: float = 0.6

    def __post_init__(self) -> None:
        if not (self.duration_s >= 0 and self.dt > 0 and self.v0 > 0):
            raise ValueError("FlightParams needs duration_s >= 0, dt > 0 and v0 > 0")
        for name in ("tau_v", "tau_alpha", "tau_beta", "tau_theta", "tau_phi", "tau_alt",
                     "turbulence_length"):
            if getattr(self, name) <= 0:
                raise ValueError(f"FlightParams.{name} must be > 0")


# --------------------------------------------------------------------------- model
def specific_force(v: np.ndarray, alpha: np.ndarray, beta: np.ndarray, phi: np.ndarray,
                   theta: np.ndarray, p: np.ndarray, q: np.ndarray, r: np.ndarray,
                   vdot: np.ndarray, alphadot: np.ndarray, betadot: np.ndarray,
                   g: float = G0) -> np.ndarray:
    """Specific force [A_x A_y A_z] (body FRD) that makes (12)-(14) exact.

    Inverts (12)-(14) through the orthonormal body-to-wind rows e_V, e_alpha,
    e_beta (module docstring). Returns an array of shape (..., 3).
    """
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    d_v = vdot
    d_a = v * cb * (alphadot - q + (p * ca + r * sa) * np.tan(beta))
    d_b = v * (betadot - p * sa + r * ca)
    ax = ca * cb * d_v - sa * d_a - ca * sb * d_b
    ay = sb * d_v + cb * d_b
    az = sa * cb * d_v + ca * d_a - sa * sb * d_b
    ax = ax + g * np.sin(theta)
    ay = ay - g * np.sin(phi) * np.cos(theta)
    az = az - g * np.cos(phi) * np.cos(theta)
    return np.stack([ax, ay, az], axis=-1)


def kinematic_model(x: np.ndarray, u: np.ndarray, g: float = G0) -> np.ndarray:
    """xdot = f(x, u) of (12)-(17) with the (13) erratum, for noise-free inputs.

    x = [V alpha beta phi theta psi], u = [A_x A_y A_z p q r]; shapes (..., 6).
    Independent of ``specific_force`` (used to test it).
    """
    v, a, b, ph, th = x[..., 0], x[..., 1], x[..., 2], x[..., 3], x[..., 4]
    ax, ay, az, p, q, r = (u[..., i] for i in range(6))
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    sph, cph, sth, cth = np.sin(ph), np.cos(ph), np.sin(th), np.cos(th)
    vdot = ((ax - g * sth) * ca * cb + (ay + g * sph * cth) * sb
            + (az + g * cph * cth) * sa * cb)  # (12)
    adot = ((-ax * sa + az * ca + g * cph * cth * ca + g * sth * sa) / (v * cb)
            + q - (p * ca + r * sa) * np.tan(b))  # (13), corrected
    bdot = ((-(ax - g * sth) * ca * sb + (ay + g * sph * cth) * cb
             - (az + g * cph * cth) * sa * sb) / v + p * sa - r * ca)  # (14)
    phdot = p + q * sph * np.tan(th) + r * cph * np.tan(th)  # (15)
    thdot = q * cph - r * sph  # (16)
    psdot = (q * sph + r * cph) / cth  # (17)
    return np.stack([vdot, adot, bdot, phdot, thdot, psdot], axis=-1)


def body_to_ned(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Direction-cosine matrix C_nb (body -> NED) of the 3-2-1 Euler angles, (..., 3, 3)."""
    cf, sf, ct, st, cp, sp = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))
    return np.stack([
        np.stack([ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp], axis=-1),
        np.stack([ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp], axis=-1),
        np.stack([-st, sf * ct, cf * ct], axis=-1),
    ], axis=-2)


def wrap_pi(a: np.ndarray) -> np.ndarray:
    """Angle wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def isa_pressure(alt_m: np.ndarray) -> np.ndarray:
    """ISA static pressure [Pa] in the troposphere."""
    return P0 * (1.0 - LAPSE * np.asarray(alt_m) / T0) ** (G0 / (R_AIR * LAPSE))


# --------------------------------------------------------------------------- flight
@dataclass
class Flight:
    """A sampled flight (``sample``): arrays on the grid ``t`` (N samples).

    x_kin   (N, 6)  kinematic state [V alpha beta phi theta psi] the IMU integrates to
    x       (N, 6)  true air-data state seen by the sensors (= x_kin without turbulence)
    u       (N, 6)  true IMU inputs [A_x A_y A_z p q r]
    u_m     (N, 6)  IMU measurements u + w                               (4)
    y_m     (N, 6)  measurements [V_m alpha_m beta_m phi_m theta_m psi_m] (psi_m wrapped)
    f       (N, 3)  injected faults [f_V f_alpha f_beta]
    xdot    (N, 6)  true state derivative of x_kin
    alt, vn, ve, vd, lat, lon (N,) position and ground velocity (truth);
    gps_* (N,) the noisy GPS values (sampled at the GPS rate by ``fly``);
    gust_ned (N, 3) turbulence velocity.
    """

    params: FlightParams
    t: np.ndarray
    x_kin: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_m: np.ndarray
    y_m: np.ndarray
    f: np.ndarray
    xdot: np.ndarray
    alt: np.ndarray
    vn: np.ndarray
    ve: np.ndarray
    vd: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    gps_vn: np.ndarray
    gps_ve: np.ndarray
    gps_vd: np.ndarray
    gps_lat: np.ndarray
    gps_lon: np.ndarray
    gps_alt: np.ndarray
    gust_ned: np.ndarray

    @property
    def boot_s(self) -> np.ndarray:
        return self.params.boot_offset_s + self.t

    def signals(self) -> dict[str, np.ndarray]:
        """The samples under the SI signal names the decoder produces (the 100 Hz ones,
        plus ``alt`` and the ISA density ``rho`` on the same grid)."""
        ym, um = self.y_m, self.u_m
        return {
            "airspeed": ym[:, 0], "aoa": ym[:, 1], "ssa": ym[:, 2],
            "roll": ym[:, 3], "pitch": ym[:, 4], "yaw": ym[:, 5],
            "p": um[:, 3], "q": um[:, 4], "r": um[:, 5],
            "gyro_x": um[:, 3], "gyro_y": um[:, 4], "gyro_z": um[:, 5],
            "ax": um[:, 0], "ay": um[:, 1], "az": um[:, 2],
            "alt": self.alt,
            "rho": RHO0 * (1.0 - LAPSE * self.alt / T0) ** (G0 / (R_AIR * LAPSE) - 1.0),
        }

    def truth_faults(self) -> list[TruthFault]:
        return [f.truth(self.params.sysid) for f in self.params.faults]


def _inputs_on_half_grid(pr: FlightParams, n: int) -> tuple[np.ndarray, ...]:
    th = np.arange(2 * n + 1) * (pr.dt / 2)
    chans = {c: np.zeros_like(th) for c in ("aileron", "elevator", "rudder")}
    for m in pr.manoeuvres:
        lo, hi = m.t_start - m.edge_s, m.t_start + 7 * m.unit_s + m.edge_s
        sel = (th >= lo) & (th <= hi)
        chans[m.channel][sel] += m.signal(th[sel])
    if pr.heading_hold:
        # racetrack: leg_s straight, then a 180 deg turn at turn_rate; repeat
        t_turn = math.pi / pr.turn_rate
        period = pr.leg_s + t_turn
        k, rem = np.divmod(th, period)
        psi_ref = pr.psi0 + math.pi * k + pr.turn_rate * np.clip(rem - pr.leg_s, 0.0, t_turn)
    else:
        psi_ref = np.zeros_like(th)
    return chans["aileron"], chans["elevator"], chans["rudder"], psi_ref


def _integrate(pr: FlightParams, n: int) -> tuple[np.ndarray, np.ndarray]:
    """RK4 of the generator ODE; returns states (n, 7) [V a b phi theta psi h] and
    (n, 6) [p q r Vdot alphadot betadot] at the samples."""
    ail, elev, rud, psi_ref = (a.tolist() for a in _inputs_on_half_grid(pr, n))
    g, dt = pr.g, pr.dt
    v_ref = pr.v0 if pr.v_ref is None else pr.v_ref
    wn, we, wd = pr.wind_ned
    alt_ref = pr.alt0
    ca0, sa0, cb0, sb0 = (math.cos(pr.alpha0), math.sin(pr.alpha0), math.cos(pr.beta0),
                          math.sin(pr.beta0))
    # sin(gamma0) = -vd/V at the initial state (air-relative flight-path angle)
    sin_gamma0 = (math.sin(pr.theta0) * ca0 * cb0
                  - math.sin(pr.phi0) * math.cos(pr.theta0) * sb0
                  - math.cos(pr.phi0) * math.cos(pr.theta0) * sa0 * cb0)
    sin, cos, tan = math.sin, math.cos, math.tan

    def deriv(s: tuple[float, ...], i: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        v, a, b, ph, th, ps, h = s
        ua, ue, ur = ail[i], elev[i], rud[i]
        sph, cph, sth, cth = sin(ph), cos(ph), sin(th), cos(th)
        ca, sa, cb, sb = cos(a), sin(a), cos(b), sin(b)
        # ground vertical speed (kinematic air velocity + mean wind), for altitude
        uu, vv, ww = v * ca * cb, v * sb, v * sa * cb
        vd_air = -sth * uu + sph * cth * vv + cph * cth * ww
        vd = vd_air + wd
        if pr.altitude_hold:
            gam = max(-pr.gamma_max, min(pr.gamma_max, (alt_ref - h) / (pr.tau_alt * v)))
            th_ref = a + gam
        else:
            th_ref = pr.theta0
        if pr.heading_hold:
            err = (psi_ref[i] - ps + math.pi) % (2 * math.pi) - math.pi
            ph_ref = max(-pr.bank_max, min(pr.bank_max, pr.k_heading * err))
        else:
            ph_ref = 0.0
        p = pr.aileron_p * ua + (ph_ref - ph) / pr.tau_phi
        thdot_d = pr.elevator_q * ue + (th_ref - th) / pr.tau_theta
        psdot_c = g * tan(ph) / v  # coordinated turn
        q = thdot_d * cph + psdot_c * sph * cth
        r = -thdot_d * sph + psdot_c * cph * cth - pr.rudder_r * ur
        vdot = (v_ref - v) / pr.tau_v - pr.energy_coupling * g * (-vd_air / v - sin_gamma0)
        a_ref = pr.alpha0 / cph if pr.bank_lift else pr.alpha0
        adot = (a_ref - a) / pr.tau_alpha + pr.elevator_alpha * pr.elevator_q * ue
        bdot = -b / pr.tau_beta + pr.rudder_beta * ur + pr.aileron_beta * ua
        phdot = p + (q * sph + r * cph) * sth / cth  # (15)
        thdot = q * cph - r * sph  # (16)
        psdot = (q * sph + r * cph) / cth  # (17)
        return (vdot, adot, bdot, phdot, thdot, psdot, -vd), (p, q, r, vdot, adot, bdot)

    states = np.empty((n, 7))
    rates = np.empty((n, 6))
    s = (pr.v0, pr.alpha0, pr.beta0, pr.phi0, pr.theta0, pr.psi0, pr.alt0)
    h2 = dt / 2
    for k in range(n):
        states[k] = s
        k1, aux = deriv(s, 2 * k)
        rates[k] = aux
        s2 = tuple(si + h2 * di for si, di in zip(s, k1, strict=True))
        k2, _ = deriv(s2, 2 * k + 1)
        s3 = tuple(si + h2 * di for si, di in zip(s, k2, strict=True))
        k3, _ = deriv(s3, 2 * k + 1)
        s4 = tuple(si + dt * di for si, di in zip(s, k3, strict=True))
        k4, _ = deriv(s4, 2 * k + 2)
        s = tuple(si + dt / 6 * (d1 + 2 * d2 + 2 * d3 + d4)
                  for si, d1, d2, d3, d4 in zip(s, k1, k2, k3, k4, strict=True))
    return states, rates


def _gusts(pr: FlightParams, n: int, rng: np.random.Generator) -> np.ndarray:
    """First-order Gauss-Markov gusts per NED axis (exact discretisation)."""
    white = rng.standard_normal((n, 3))
    if pr.turbulence_sigma <= 0.0:
        return np.zeros((n, 3))
    # w[k] = phi w[k-1] + sigma sqrt(1 - phi^2) n[k], w[0] = sigma n[0] (stationary)
    phi = math.exp(-pr.dt * pr.v0 / pr.turbulence_length)
    out = np.empty((n, 3))
    out[0] = pr.turbulence_sigma * white[0]
    if n > 1:
        b = [pr.turbulence_sigma * math.sqrt(1.0 - phi * phi)]
        out[1:], _ = lfilter(b, [1.0, -phi], white[1:], axis=0, zi=(phi * out[0])[None, :])
    return out


def sample(pr: FlightParams) -> Flight:
    """Simulate the flight ``pr`` and return all samples (no MAVLink).

    Random draws, in this fixed order from ``numpy.random.default_rng(seed)``:
    gust white noise (N, 3), IMU noise (N, 6), measurement noise (N, 6), GPS
    velocity noise (N, 3), GPS position noise (N, 3). ``fly`` emits exactly these
    samples, so the fast path and the log share every draw.
    """
    n = int(round(pr.duration_s / pr.dt)) + 1
    t = np.arange(n) * pr.dt
    st, rates = _integrate(pr, n)
    rng = np.random.default_rng(pr.seed)
    gust = _gusts(pr, n, rng)
    w_imu = rng.standard_normal((n, 6)) * np.array([pr.sigma_accel] * 3 + [pr.sigma_gyro] * 3)
    v_meas = rng.standard_normal((n, 6)) * np.array(
        [pr.sigma_airspeed, pr.sigma_vane, pr.sigma_vane] + [pr.sigma_attitude] * 3)
    n_gps_v = rng.standard_normal((n, 3)) * pr.sigma_gps_vel
    n_gps_p = rng.standard_normal((n, 3)) * pr.sigma_gps_pos

    x_kin = st[:, :6]
    v, a, b, ph, th, ps = x_kin.T
    p, q, r, vdot, adot, bdot = rates.T
    acc = specific_force(v, a, b, ph, th, p, q, r, vdot, adot, bdot, pr.g)
    u = np.column_stack([acc, p, q, r])
    xdot = np.column_stack([vdot, adot, bdot, kinematic_model(x_kin, u, pr.g)[:, 3:]])

    # air velocity in body axes; ground velocity NED = C_nb u_kin + wind
    c_nb = body_to_ned(ph, th, ps)
    u_kin = np.column_stack([v * np.cos(a) * np.cos(b), v * np.sin(b),
                             v * np.sin(a) * np.cos(b)])
    v_ned = np.einsum("nij,nj->ni", c_nb, u_kin) + np.asarray(pr.wind_ned)
    u_air = u_kin - np.einsum("nji,nj->ni", c_nb, gust)  # C_bn = C_nb^T
    v_air = np.linalg.norm(u_air, axis=1)
    x = np.column_stack([v_air, np.arctan2(u_air[:, 2], u_air[:, 0]),
                         np.arcsin(u_air[:, 1] / v_air), ph, th, ps])

    f = np.zeros((n, 3))
    for flt in pr.faults:
        f[:, SENSORS[flt.sensor][1]] += flt.value(t)
    vm = pr.vanes
    y_true = np.column_stack([
        x[:, 0],
        vm.c_alpha0 + (1.0 + vm.c_up) * x[:, 1] + vm.x_alpha * q / x[:, 0],  # (69)
        vm.c_beta0 + (1.0 + vm.c_si) * x[:, 2] - vm.x_beta * r / x[:, 0]
        + vm.z_beta * p / x[:, 0],  # (70)
        ph, th, ps])
    y_m = y_true + v_meas
    y_m[:, :3] += f
    y_m[:, 5] = wrap_pi(y_m[:, 5])

    north = cumulative_trapezoid(v_ned[:, 0], t, initial=0.0)
    east = cumulative_trapezoid(v_ned[:, 1], t, initial=0.0)
    lat = pr.lat0 + np.degrees(north / EARTH_RADIUS)
    lon = pr.lon0 + np.degrees(east / (EARTH_RADIUS * math.cos(math.radians(pr.lat0))))
    alt = st[:, 6]
    gps_v = v_ned + n_gps_v
    return Flight(
        params=pr, t=t, x_kin=x_kin, x=x, u=u, u_m=u + w_imu, y_m=y_m, f=f, xdot=xdot,
        alt=alt, vn=v_ned[:, 0], ve=v_ned[:, 1], vd=v_ned[:, 2], lat=lat, lon=lon,
        gps_vn=gps_v[:, 0], gps_ve=gps_v[:, 1], gps_vd=gps_v[:, 2],
        gps_lat=lat + np.degrees(n_gps_p[:, 0] / EARTH_RADIUS),
        gps_lon=lon + np.degrees(n_gps_p[:, 1] / (EARTH_RADIUS * math.cos(
            math.radians(pr.lat0)))),
        gps_alt=alt + n_gps_p[:, 2], gust_ned=gust)


def _every(rate_hz: float, dt: float) -> int:
    return max(1, int(round(1.0 / (rate_hz * dt))))


def emit(flight: Flight, emitter: MavEmitter, t0_unix: float = T0_UNIX,
         chunk: int = 6000) -> None:
    """Write the samples of ``flight`` as MAVLink messages (order: module docstring).

    Rows are converted to Python floats ``chunk`` samples at a time, so an hour of
    flight does not hold millions of float objects at once.
    """
    pr = flight.params
    k_hb, k_gps, k_gpi = (_every(pr.heartbeat_hz, pr.dt), _every(pr.gps_hz, pr.dt),
                          _every(pr.global_position_hz, pr.dt))
    table = np.column_stack([
        flight.t, flight.boot_s, flight.u_m, flight.y_m,
        flight.alt, flight.vn, flight.ve, flight.vd, flight.lat, flight.lon,
        flight.gps_vn, flight.gps_ve, flight.gps_lat, flight.gps_lon, flight.gps_alt,
        isa_pressure(flight.alt), T0 - LAPSE * flight.alt])
    alt0, throttle = pr.alt0, pr.throttle
    hypot, atan2 = math.hypot, math.atan2
    for c0 in range(0, len(table), chunk):
        for k, row in enumerate(table[c0:c0 + chunk].tolist(), start=c0):
            (t, bs, ax, ay, az, p, q, r, v_m, a_m, b_m, ph_m, th_m, ps_m,
             alt, vn, ve, vd, lat, lon, g_vn, g_ve, g_lat, g_lon, g_alt, press, temp) = row
            tu = t0_unix + t
            if k % k_hb == 0:
                emitter.heartbeat(tu)
            if k % k_gps == 0:
                emitter.gps_raw_int(tu, bs, g_lat, g_lon, g_alt, hypot(g_vn, g_ve),
                                    atan2(g_ve, g_vn))
            if k % k_gpi == 0:
                emitter.global_position_int(tu, bs, lat, lon, alt, alt - alt0, vn, ve, vd, ps_m)
            emitter.highres_imu(tu, bs, ax, ay, az, p, q, r, press, temp)
            emitter.attitude(tu, bs, ph_m, th_m, ps_m, p, q, r)
            emitter.aoa_ssa(tu, bs, a_m, b_m)
            emitter.vfr_hud(tu, v_m, hypot(vn, ve), ps_m, throttle, alt, -vd)


def fly(pr: FlightParams, emitter: MavEmitter, t0_unix: float = T0_UNIX) -> list[TruthFault]:
    """Simulate ``pr``, emit its telemetry through ``emitter``, return the truth faults."""
    flight = sample(pr)
    emit(flight, emitter, t0_unix)
    return flight.truth_faults()


# --------------------------------------------------------------------------- presets
def table1_params(seed: int = 1) -> FlightParams:
    """The paper's multiple-fault case: x0 (50), aileron 3-2-1-1 at 10-17 s, Table 1."""
    return FlightParams(duration_s=70.0, seed=seed, faults=table1_faults())


def table2_params(seed: int = 1) -> FlightParams:
    """The paper's simultaneous-fault case: x0 (50), aileron 3-2-1-1, Table 2."""
    return FlightParams(duration_s=50.0, seed=seed, faults=table2_faults())


def nominal_params(seed: int = 1, duration_s: float = 90.0) -> FlightParams:
    """Fault-free flight with a 3-2-1-1 on each channel."""
    return FlightParams(duration_s=duration_s, seed=seed, manoeuvres=(
        Manoeuvre("aileron", 10.0), Manoeuvre("elevator", 30.0), Manoeuvre("rudder", 50.0),
        Manoeuvre("aileron", 70.0, amplitude=-1.0)))


def reallife_table1_params(seed: int = 1) -> FlightParams:
    """Table 1 faults seen through the boom model (68)-(70), with mild wind and gusts."""
    return FlightParams(duration_s=70.0, seed=seed, faults=table1_faults(),
                        vanes=REALLIFE_VANES, wind_ned=(4.0, -3.0, 0.0),
                        turbulence_sigma=0.1,
                        manoeuvres=(Manoeuvre("aileron", 10.0), Manoeuvre("elevator", 24.0),
                                    Manoeuvre("rudder", 42.0)))


def long_flight_params(duration_s: float = 3600.0, seed: int = 1,
                       turbulence_sigma: float = 0.3, **kw: object) -> FlightParams:
    """A long fault-free flight: racetrack, altitude hold, wind, gusts, a 3-2-1-1 a minute."""
    pr = FlightParams(duration_s=duration_s, seed=seed, altitude_hold=True, heading_hold=True,
                      wind_ned=(5.0, -3.0, 0.0), turbulence_sigma=turbulence_sigma,
                      manoeuvres=periodic_manoeuvres(duration_s))
    return replace(pr, **kw)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- scenarios
def _run(pr: FlightParams, factory: EmitterFactory) -> list[TruthFault]:
    return fly(pr, factory(pr.sysid))


@scenario("airdata_table1", "Lu et al. Table 1: V bias, alpha drift, beta oscillation "
          "(one at a time), 70 s, aileron 3-2-1-1")
def _table1(factory: EmitterFactory, seed: int) -> list[TruthFault]:
    return _run(table1_params(seed), factory)


@scenario("airdata_table2", "Lu et al. Table 2: simultaneous V/alpha/beta faults, 50 s")
def _table2(factory: EmitterFactory, seed: int) -> list[TruthFault]:
    return _run(table2_params(seed), factory)


@scenario("airdata_nominal", "Fault-free air-data flight, 90 s, 3-2-1-1 on each channel")
def _nominal(factory: EmitterFactory, seed: int) -> list[TruthFault]:
    return _run(nominal_params(seed), factory)


@scenario("airdata_reallife_table1", "Table 1 faults through the boom vane model (68)-(70), "
          "wind and light gusts, 70 s")
def _reallife(factory: EmitterFactory, seed: int) -> list[TruthFault]:
    return _run(reallife_table1_params(seed), factory)
