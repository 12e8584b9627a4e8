"""Lateral-directional model of the Vireo flying wing and its MMAE design models.

Venkataraman, Bauer, Seiler & Vanek, "Comparison of fault detection and
isolation methods for a small unmanned aircraft" (papers/venkataraman-elevon-
fdi-comparison.txt), Appendix (15)-(17) and Section 3.3.1 (9)-(11).

Symbols (SI units throughout, angles in radians):

- x = [v, p, r, φ]ᵀ: side velocity [m/s], roll rate, yaw rate [rad/s], roll angle [rad];
- u = [δl, δr]ᵀ: left / right elevon deflection [rad], positive trailing edge down;
  the virtual aileron is δa = (δr − δl)/2 and the virtual elevator δe = (δl + δr)/2;
- ẋ = A x + B u (16)/(17) at the trim airspeed of 15.4 m/s; B_lat2 = B_lat·[−½, ½];
- G_a(s) = ω_a² / (s² + 2ζ_a ω_a s + ω_a²): elevon actuator (ζ_a = 0.77, ω_a = 62.8 rad/s);
- τ_f = 0.05 s: the closed-loop delay, modelled for the MMAE as a measurement delay on
  y = [r, φ]ᵀ by a chain of n_d two-dimensional delay states (10), n_d = ⌊τ_f/Δt⌋
  (92 Hz → 4, 46 Hz → 2, as the paper counts its states);
- stuck models (11): the stuck elevon's position is an extra constant state u(l)
  (driven by a small random walk in the filter), the other elevon stays an input.

Everything here is pure numerics; the numbers come from the profile.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete

#: indices into x = [v, p, r, φ]
V, P, R, PHI = 0, 1, 2, 3
#: the elevons, as column indices of B_lat2
LEFT, RIGHT = 0, 1


def delay_steps(tau: float, dt: float) -> int:
    """Number of delay states per output, n_d = ⌊τ_f/Δt⌋ (Section 3.3.1: "with this
    sampling time [0.0109 s] at least four delay states"; 46 Hz saves 2 per output)."""
    if dt <= 0.0:
        raise ValueError("sample interval must be positive")
    return max(0, math.floor(tau / dt + 1e-9))


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ẋ = a x + b u (inputs held over Δt)."""
    a = np.atleast_2d(np.asarray(a, float))
    b = np.asarray(b, float).reshape(a.shape[0], -1)
    n, m = b.shape
    ad, bd, *_ = cont2discrete((a, b, np.zeros((1, n)), np.zeros((1, m))), dt, method="zoh")
    return ad, bd


@dataclass(frozen=True)
class LateralModel:
    """G_lat2 of (17): ẋ = A x + B u, x = [v, p, r, φ], u = [δl, δr] (radians)."""

    a: np.ndarray  # (4, 4)
    b: np.ndarray  # (4, 2)

    @classmethod
    def from_aileron(cls, a_lat: list[list[float]], b_lat: list[float]) -> LateralModel:
        """Build (17) from (16): B_lat2 = B_lat [−½, ½] since δa = (δr − δl)/2."""
        a = np.asarray(a_lat, float)
        b1 = np.asarray(b_lat, float).reshape(4, 1)
        if a.shape != (4, 4):
            raise ValueError(f"A_lat must be 4x4, got {a.shape}")
        return cls(a, b1 @ np.array([[-0.5, 0.5]]))

    def discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(A_d, B_d) of the plain discrete model (9) at sample interval Δt."""
        return zoh(self.a, self.b, dt)


@dataclass(frozen=True)
class DesignModel:
    """One discrete MMAE design model (10) or (11): x⁺ = A x + B u, y = C x.

    ``n_delay`` delay states per output; ``stuck`` is None (nominal), LEFT or RIGHT.
    For a stuck model the last state is the stuck position u(l) and ``b`` has
    only the healthy elevon's column (still indexed by the two-element command
    vector: the stuck elevon's column is zero).
    """

    a: np.ndarray
    b: np.ndarray  # (n, 2): columns for δl, δr
    c: np.ndarray  # (2, n): y = [r, φ] delayed by n_delay samples
    n_delay: int
    stuck: int | None

    @property
    def n(self) -> int:
        return self.a.shape[0]


def design_model(model: LateralModel, dt: float, n_delay: int, stuck: int | None) -> DesignModel:
    """Augmented discrete models of Section 3.3.1.

    Nominal (10): x_a = [x¹; x²; …; x^{n_d+1}], x¹ = [v, p, r, φ] the plant,
    x^{i+1}_{k+1} = x^i_k (x² takes [r, φ] = [0 I₂] x¹), y_{k+1} = x^{n_d+1}_{k+1}.
    Stuck (11): x_aF = [x_a; u(l)], x¹_{k+1} = A x¹_k + B(:,l) u(l) + B(:,j) u(j)_k,
    u(l)_{k+1} = u(l)_k. The plant part (A, B) is the ZOH discretisation of (17).
    """
    ad, bd = model.discrete(dt)
    n = 4 + 2 * n_delay + (0 if stuck is None else 1)
    a = np.zeros((n, n))
    b = np.zeros((n, 2))
    a[:4, :4] = ad
    b[:4, :] = bd
    prev = slice(R, PHI + 1)  # [0 I₂] picks r, φ of x¹
    for i in range(n_delay):
        cur = slice(4 + 2 * i, 6 + 2 * i)
        a[cur, prev] = np.eye(2)
        prev = cur
    c = np.zeros((2, n))
    c[:, prev] = np.eye(2)
    if stuck is not None:
        a[:4, -1] = bd[:, stuck]
        a[-1, -1] = 1.0
        b[:, stuck] = 0.0
    return DesignModel(a, b, c, n_delay, stuck)


class Actuator:
    """Discrete elevon actuator G_a(s) = ω²/(s² + 2ζω s + ω²) (Section 2.1), one
    independent channel per column of the input (ZOH at Δt, unit DC gain).

    The MMAE filters the commands through it (Section 3.3.1, "the filtered commanded
    inputs are the inputs of the estimators"). ``step(u)`` returns the output after
    the input has been held for one sample.
    """

    def __init__(self, zeta: float, omega: float, dt: float, channels: int = 2) -> None:
        a = np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]])
        b = np.array([[0.0], [omega * omega]])
        self.ad, bd = zoh(a, b, dt)
        self.bd = bd[:, 0]
        self._bd_col = bd
        self.x = np.zeros((2, channels))

    def reset(self, u: np.ndarray) -> None:
        """Start at rest at the position ``u`` (steady state of a constant input)."""
        self.x[0, :] = u
        self.x[1, :] = 0.0

    def step(self, u: np.ndarray) -> np.ndarray:
        self.x = self.ad @ self.x + self._bd_col * u
        return self.x[0]


# --------------------------------------------------------------------------------------
# Synthetic closed-loop flight of the linear models, for tests and benchmarks.
# (The full simulator with MAVLink output is groundfdi.sim.vireo; this one is the
# design model itself in closed loop, so its results are a best case.)


@dataclass(frozen=True)
class SyntheticFlight:
    """Settings of ``simulate_closed_loop`` (angles in radians, SI units)."""

    duration: float = 60.0
    rate: float = 92.0  # telemetry / controller rate [Hz]
    substeps: int = 4  # plant integration steps per sample
    #: roll command schedule: (t_start, φ_cmd) pairs, piecewise constant
    roll_schedule: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    elevator_trim: float = math.radians(-2.0)
    k_phi: float = 0.5  # roll controller: δa_c = −(k_φ (φ_c − φ) + k_i ∫ − k_p p)
    k_p: float = 0.05
    k_i: float = 0.2
    k_theta: float = 0.4  # pitch controller: δe_c = δe0 + k_θ θ + k_q q
    k_q: float = 0.04
    turbulence: tuple[float, float, float] = (0.3, 0.4, 0.08)  # std of v̇, ṗ, ṙ gusts
    gust_tau: float = 0.3  # [s] Gauss-Markov correlation time of the gusts
    noise_rate: float = math.radians(0.3)  # gyro noise std [rad/s]
    noise_angle: float = math.radians(0.1)  # roll-angle noise std [rad]
    delay: float = 0.05
    actuator_zeta: float = 0.77
    actuator_omega: float = 62.8
    position_limits: tuple[float, float] = (math.radians(-30.0), math.radians(20.0))
    rate_limit: float = math.radians(338.0)
    #: stuck fault: (elevon LEFT/RIGHT, t_start, position [rad] or None = where it is)
    fault: tuple[int, float, float | None] | None = None
    seed: int = 1


def rectangle_schedule(
    legs: int, leg_s: float, turn_s: float, bank: float, start: float = 0.0
) -> tuple[tuple[float, float], ...]:
    """Straight legs of ``leg_s`` separated by banked turns of ``turn_s`` at ``bank``
    (the rectangular pattern of the paper's test flights, Section 4)."""
    out: list[tuple[float, float]] = []
    t = start
    for _ in range(legs):
        out.append((t, 0.0))
        t += leg_s
        out.append((t, bank))
        t += turn_s
    out.append((t, 0.0))
    return tuple(out)


def simulate_closed_loop(
    model: LateralModel,
    a_lon: np.ndarray,
    b_lon: np.ndarray,
    flight: SyntheticFlight,
) -> dict[str, np.ndarray]:
    """Fly the lateral model (16)/(17) and the short-period model (15) in closed loop
    with simple roll and pitch controllers, the actuators (delay, rate limit, G_a,
    position limits), Gauss-Markov turbulence and sensor noise.

    Returns arrays sampled at ``flight.rate``: ``t``, measured ``p``, ``r``, ``phi``,
    commanded ``cmd_left``/``cmd_right`` and true ``pos_left``/``pos_right`` [rad].
    """
    f = flight
    rng = np.random.default_rng(f.seed)
    dt = 1.0 / f.rate
    h = dt / f.substeps
    n = int(round(f.duration * f.rate))
    ad, bd = zoh(model.a, model.b, h)
    lon_ad, lon_bd = zoh(np.asarray(a_lon, float), np.asarray(b_lon, float).reshape(2, 1), h)
    lon_bd = lon_bd[:, 0]
    act_a = np.array([[0.0, 1.0], [-f.actuator_omega**2, -2 * f.actuator_zeta * f.actuator_omega]])
    act_ad, act_bd = zoh(act_a, np.array([[0.0], [f.actuator_omega**2]]), h)
    act_bd = act_bd[:, 0]
    n_fifo = max(0, int(round(f.delay / h)))
    gust_phi = math.exp(-h / f.gust_tau)
    gust_sig = np.asarray(f.turbulence) * math.sqrt(1 - gust_phi**2)
    lo, hi = f.position_limits
    sched_t = np.array([s[0] for s in f.roll_schedule])
    sched_v = np.array([s[1] for s in f.roll_schedule])

    x = np.zeros(4)
    lon = np.zeros(2)
    theta = 0.0
    gust = np.zeros(3)
    trim = np.array([f.elevator_trim, f.elevator_trim])
    act = np.vstack([trim, np.zeros(2)])
    limited = trim.copy()
    fifo = deque([trim.copy() for _ in range(n_fifo)])
    integ = 0.0
    stuck_pos: float | None = None
    out = {k: np.empty(n) for k in ("t", "p", "r", "phi", "cmd_left", "cmd_right", "pos_left", "pos_right")}
    for k in range(n):
        t = k * dt
        p_m = x[P] + rng.normal(0.0, f.noise_rate)
        r_m = x[R] + rng.normal(0.0, f.noise_rate)
        phi_m = x[PHI] + rng.normal(0.0, f.noise_angle)
        phi_c = sched_v[np.searchsorted(sched_t, t, side="right") - 1]
        err = phi_c - phi_m
        integ += err * dt
        d_a = -(f.k_phi * err + f.k_i * integ - f.k_p * p_m)
        d_e = f.elevator_trim + f.k_theta * theta + f.k_q * lon[0]
        cmd = np.clip(np.array([d_e - d_a, d_e + d_a]), lo, hi)
        for k_name, val in (("t", t), ("p", p_m), ("r", r_m), ("phi", phi_m)):
            out[k_name][k] = val
        out["cmd_left"][k], out["cmd_right"][k] = cmd
        out["pos_left"][k], out["pos_right"][k] = act[0]
        for _ in range(f.substeps):
            fifo.append(cmd)
            delayed = fifo.popleft()
            limited = limited + np.clip(delayed - limited, -f.rate_limit * h, f.rate_limit * h)
            act = act_ad @ act + np.outer(act_bd, limited)
            np.clip(act[0], lo, hi, out=act[0])
            if f.fault is not None and t >= f.fault[1]:
                side = f.fault[0]
                if stuck_pos is None:
                    stuck_pos = float(act[0, side]) if f.fault[2] is None else f.fault[2]
                act[0, side] = stuck_pos
                act[1, side] = 0.0
            gust = gust_phi * gust + gust_sig * rng.standard_normal(3)
            x = ad @ x + bd @ act[0]
            x[:3] += gust * h
            lon = lon_ad @ lon + lon_bd * (0.5 * (act[0, 0] + act[0, 1]) - f.elevator_trim)
            theta += lon[0] * h
    return out
