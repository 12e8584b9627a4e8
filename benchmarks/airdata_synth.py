"""Small seeded synthetic flights for the ``airdata`` pipeline's tests and benchmarks.

The true state is the kinematic model (12)-(17) itself, integrated with RK4 on 4 sub-steps per
sample from smooth true IMU inputs (steady flight at Lu et al.'s x_0 (50), a 3-2-1-1 roll-rate
input 10-17 s and gentle pitch/throttle excitation); the measured IMU adds white noise of the
paper's sigma_w, the air-data and attitude outputs noise of sigma_v and the faults of Table 1 or
Table 2. Optional air-mass motion (first-order Gauss-Markov gusts) changes V, alpha, beta as
the vanes see them without any inertial acceleration: the model error that the kinematic
filter meets in turbulence.

This is not the project simulator (``groundfdi.sim.airdata``); it only gives the tests a
truth that satisfies the filter's model exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from groundfdi.methods.airdata_model import f_kin, trim_inputs

X0_TRUE = np.array([90.0, 0.056, 0.0, 0.0, 0.0037, 0.0])  # Lu et al. (50)
SIGMA_W = np.array([1e-3, 1e-3, 1e-3, 1.8e-5, 1.8e-5, 1.8e-5])
SIGMA_V = np.array([0.1, 0.0018, 0.0018, 0.0018, 0.0018, 0.0018])

FaultFn = Callable[[np.ndarray], np.ndarray]


@dataclass
class FaultSpec:
    sensor: int  # 0 V, 1 alpha, 2 beta
    kind: str  # bias | drift | oscillatory
    t_start: float
    t_end: float
    fn: FaultFn  # fault value at the times t (inside the window)
    units: str

    def value(self, t: np.ndarray) -> np.ndarray:
        on = (t > self.t_start) & (t < self.t_end)
        out = np.zeros_like(t)
        out[on] = self.fn(t[on])
        return out


def table1() -> list[FaultSpec]:
    """Lu et al. Table 1 (multiple faults). Drift values start from zero at the window start."""
    return [
        FaultSpec(0, "bias", 10.0, 20.0, lambda t: np.full_like(t, 2.0), "m/s"),
        FaultSpec(1, "drift", 30.0, 40.0, lambda t: 0.01 * (t - 30.0), "rad"),
        FaultSpec(2, "oscillatory", 50.0, 60.0, lambda t: -2 * np.pi * np.sin(np.pi * t) / 180, "rad"),
    ]


def table2() -> list[FaultSpec]:
    """Lu et al. Table 2 (simultaneous faults)."""
    return [
        FaultSpec(0, "oscillatory", 10.0, 20.0, lambda t: 2.0 * np.sin(np.pi * t), "m/s"),
        FaultSpec(1, "drift", 10.0, 20.0, lambda t: 0.01 * (t - 10.0), "rad"),
        FaultSpec(2, "drift", 10.0, 20.0, lambda t: -0.01 * (t - 10.0), "rad"),
        FaultSpec(0, "drift", 30.0, 40.0, lambda t: -0.2 * (t - 30.0), "m/s"),
        FaultSpec(1, "bias", 30.0, 40.0, lambda t: np.full_like(t, -2 * np.pi / 180), "rad"),
        FaultSpec(2, "oscillatory", 30.0, 40.0, lambda t: -2 * np.pi * np.sin(np.pi * t) / 180, "rad"),
    ]


def true_inputs(t: float, x: np.ndarray, manoeuvre_period: float = 0.0) -> np.ndarray:
    """True IMU inputs: trim at the current attitude plus a 3-2-1-1 roll rate 10-17 s (roll
    about the velocity vector, r = p tan(alpha)), small pitch-rate and longitudinal-acceleration
    waves. ``manoeuvre_period`` > 0 repeats the 3-2-1-1 every so many seconds (long runs)."""
    u = trim_inputs(x)
    tm = t % manoeuvre_period if manoeuvre_period > 0 else t
    p = 0.0
    if 10.0 <= tm < 17.0:
        k = tm - 10.0
        amp = 0.06  # rad/s
        p = amp * (1.0 if k < 3 else -1.0 if k < 5 else 1.0 if k < 6 else -1.0)
    p -= 0.2 * x[3]  # keep the bank angle bounded
    u[3] = p
    u[5] = p * math.tan(x[1])
    u[4] = 0.004 * math.sin(2 * math.pi * t / 23.0) - 0.1 * (x[4] - 0.0037)
    u[0] += 0.3 * math.sin(2 * math.pi * t / 37.0)
    u[2] -= x[0] * u[4]  # lift follows the pitch rate: the flight path curves with q
    return u


@dataclass
class Flight:
    t: np.ndarray
    x: np.ndarray  # (n, 6) true state as the sensors see it (with gusts)
    u_m: np.ndarray  # (n, 6) measured IMU
    y: np.ndarray  # (n, 6) measured outputs incl. faults
    faults: np.ndarray  # (n, 3) injected fault values
    specs: list[FaultSpec] = field(default_factory=list)


def fly(
    duration: float,
    seed: int,
    faults: list[FaultSpec] | None = None,
    dt: float = 0.01,
    gust_sigma: tuple[float, float, float] = (0.0, 0.0, 0.0),
    gust_tau: float = 5.0,
    manoeuvre_period: float = 0.0,
    x0: np.ndarray = X0_TRUE,
) -> Flight:
    """Integrate the true state and make the noisy measurements of one flight."""
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt)) + 1
    t = np.arange(n) * dt
    x = np.empty((n, 6))
    u = np.empty((n, 6))
    xi = np.array(x0, float)
    sub = 4
    h = dt / sub
    for k in range(n):
        x[k] = xi
        u[k] = true_inputs(t[k], xi, manoeuvre_period)
        if k == n - 1:
            break
        for j in range(sub):
            tj = t[k] + j * h
            k1 = f_kin(xi, true_inputs(tj, xi, manoeuvre_period))
            xm = xi + 0.5 * h * k1
            um = true_inputs(tj + 0.5 * h, xm, manoeuvre_period)
            k2 = f_kin(xm, um)
            k3 = f_kin(xi + 0.5 * h * k2, um)
            xe = xi + h * k3
            k4 = f_kin(xe, true_inputs(tj + h, xe, manoeuvre_period))
            xi = xi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    xs = x.copy()
    if any(gust_sigma):
        a = math.exp(-dt / gust_tau)
        g = np.zeros(3)
        gs = np.array(gust_sigma)
        e = rng.standard_normal((n, 3)) * gs * math.sqrt(1 - a * a)
        gust = np.empty((n, 3))
        for k in range(n):
            g = a * g + e[k]
            gust[k] = g
        xs[:, 0] += gust[:, 0]
        xs[:, 1] += gust[:, 1]
        xs[:, 2] += gust[:, 2]
    fv = np.zeros((n, 3))
    for spec in faults or []:
        fv[:, spec.sensor] += spec.value(t)
    u_m = u + rng.standard_normal((n, 6)) * SIGMA_W
    y = xs + rng.standard_normal((n, 6)) * SIGMA_V
    y[:, :3] += fv
    y[:, 5] = (y[:, 5] + np.pi) % (2 * np.pi) - np.pi
    return Flight(t, xs, u_m, y, fv, list(faults or []))
