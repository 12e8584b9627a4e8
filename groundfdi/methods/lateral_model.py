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
    u(l)_{k+1} = u(l)_k.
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
        self.x = np.zeros((2, channels))

    def reset(self, u: np.ndarray) -> None:
        """Start at rest at the position ``u`` (steady state of a constant input)."""
        self.x[0, :] = u
        self.x[1, :] = 0.0

    def step(self, u: np.ndarray) -> np.ndarray:
        self.x = self.ad @ self.x + np.outer(self.bd, u)
        return self.x[0]
