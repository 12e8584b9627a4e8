"""Wind and pitot-scale EKF of Hansen & Blanke, Section V, eqs. (5)-(17).

The aircraft's air-relative velocity, ground velocity and wind form the triangle
``v_g = v_rel + v_w`` (vectors), so by the cosine rule (5)

    v_rel^2 = v_w^2 + v_g^2 - 2 v_g v_w cos(psi_w - psi_g)

with
    v_w    wind speed [m/s],
    psi_w  direction the wind blows *towards* [rad from north] (DESIGN.md erratum:
           MAVLink's ``WIND.direction`` is where it comes from),
    v_g    GPS ground speed [m/s], psi_g GPS course over ground [rad],
    a      pitot scale factor, v_pitot ~= cos(alpha) cos(beta) v_rel ~= a v_rel (6).

The state x = [v_w, psi_w, a] is a random walk (7); the measurement is the pitot
airspeed as TAS, predicted by (8)/(9)

    h(x) = a D,   D = sqrt(v_w^2 + v_g^2 - 2 v_g v_w cos(psi_w - psi_g)).

The Jacobian (10) is mis-printed in the paper; derived here (and tested against
numerical differentiation and sympy in ``tests/test_wind_ekf.py``):

    dh/dv_w   = a (v_w - v_g cos(psi_w - psi_g)) / D
    dh/dpsi_w = a v_g v_w sin(psi_w - psi_g) / D
    dh/da     = D

The filter is the textbook EKF (11)-(16), with two safeguards for gusty air (heavy-
tailed, correlated innovations the random-walk model does not describe): the state
correction uses the innovation clipped at ``innovation_clip`` standard deviations, and
a is projected onto ``scale_bounds``. Its innovation (13), unclipped, is the residual
R1 = v_pitot - a_hat D_hat (17, parentheses corrected). The random-walk intensities
are given per second so the filter behaves the same at any telemetry rate:
Q_k = diag(q) * dt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_TWO_PI = 2.0 * math.pi


def wrap_pi(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi


def gps_airspeed(v_w: float, psi_w: float, v_g: float, psi_g: float) -> float:
    """D of (5): airspeed magnitude implied by the GPS ground velocity and the wind."""
    d2 = v_w * v_w + v_g * v_g - 2.0 * v_g * v_w * math.cos(psi_w - psi_g)
    return math.sqrt(max(d2, 0.0))


def measurement(x: np.ndarray, v_g: float, psi_g: float) -> float:
    """h(x) of (8)/(9): the pitot reading predicted from state x and GPS."""
    return float(x[2]) * gps_airspeed(float(x[0]), float(x[1]), v_g, psi_g)


def jacobian(x: np.ndarray, v_g: float, psi_g: float, d_min: float = 1e-3) -> np.ndarray:
    """dh/dx (corrected (10)) as a length-3 array [dh/dv_w, dh/dpsi_w, dh/da].

    ``d_min`` keeps the derivative finite when the airspeed D is ~0 (never in flight).
    """
    v_w, psi_w, a = float(x[0]), float(x[1]), float(x[2])
    dpsi = psi_w - psi_g
    c, s = math.cos(dpsi), math.sin(dpsi)
    d = max(math.sqrt(max(v_w * v_w + v_g * v_g - 2.0 * v_g * v_w * c, 0.0)), d_min)
    return np.array([a * (v_w - v_g * c) / d, a * v_g * v_w * s / d, d])


@dataclass
class WindEKFTuning:
    """Noise model of the EKF (all from the profile)."""

    q_wind_speed: float  # random-walk intensity of v_w [m^2/s^3]
    q_wind_dir: float  # random-walk intensity of psi_w [rad^2/s]
    q_scale: float  # random-walk intensity of a [1/s]
    r_pitot: float  # pitot measurement noise variance R [m^2/s^2]
    innovation_clip: float = math.inf  # state update uses y clipped to +-clip sqrt(S) (gust outliers)
    scale_bounds: tuple[float, float] = (0.0, math.inf)  # a is projected onto this interval


class WindEKF:
    """EKF (11)-(16) on x = [v_w, psi_w, a] with the pitot TAS as measurement.

    ``step(v_pitot, v_g, psi_g, dt)`` predicts over ``dt`` and, unless ``frozen``,
    updates; it returns the innovation R1 (13)/(17), which is computed from the
    predicted state either way. While frozen (adaptation halted, Section VIII) the
    state and covariance stay put, so the wind estimate does not learn a faulty pitot.
    """

    def __init__(self, tuning: WindEKFTuning, x0: tuple[float, float, float], p0: tuple[float, float, float]) -> None:
        self.tuning = tuning
        self.q = np.array([tuning.q_wind_speed, tuning.q_wind_dir, tuning.q_scale])
        self.x = np.array(x0, dtype=float)
        self.P = np.diag(np.asarray(p0, dtype=float))
        self.frozen = False
        self.innovation = 0.0
        self.innovation_var = tuning.r_pitot

    def predicted(self, v_g: float, psi_g: float) -> float:
        """a_hat * D_hat: the GPS-plus-wind airspeed v_gps2air (pitot scale included)."""
        return measurement(self.x, v_g, psi_g)

    def step(self, v_pitot: float, v_g: float, psi_g: float, dt: float) -> float:
        """One time update (11)-(12) and measurement update (13)-(16); returns R1."""
        x, P = self.x, self.P
        h = measurement(x, v_g, psi_g)
        y = v_pitot - h  # (13)
        self.innovation = y
        if self.frozen:
            return y
        P[np.diag_indices(3)] += self.q * max(dt, 0.0)  # (12), Q_k = diag(q) dt
        H = jacobian(x, v_g, psi_g)
        PHt = P @ H
        S = float(H @ PHt) + self.tuning.r_pitot
        self.innovation_var = S
        K = PHt / S  # (14)
        lim = self.tuning.innovation_clip * math.sqrt(S)
        x += K * min(max(y, -lim), lim)  # (15), robust: a gust is not a Gaussian outlier
        P -= np.outer(K, PHt)  # (16) (I - K H) P, P symmetric
        lo, hi = self.tuning.scale_bounds
        x[2] = min(max(x[2], lo), hi)
        self._normalise()
        return y

    def _normalise(self) -> None:
        """Keep v_w >= 0 and psi_w in [-pi, pi): (v_w, psi_w) and (-v_w, psi_w + pi) are the same wind."""
        x = self.x
        if x[0] < 0.0:
            x[0] = -x[0]
            x[1] += math.pi
            J = np.array([-1.0, 1.0, 1.0])
            self.P *= np.outer(J, J)
        x[1] = wrap_pi(float(x[1]))


class WindTriangleLS:
    """Batch least-squares wind for starting the EKF (the EKF's linearisation cannot recover
    from a wind guessed 180 degrees wrong, and the first straight leg cannot tell).

    Squaring (5) with the pitot scale a known (calibrated) gives, per sample,

        -2 v_gn w_n - 2 v_ge w_e + c = (v_pitot / a)^2 - v_g^2,   c = |w|^2,

    linear in the wind vector w = (w_n, w_e) once c is fixed. ``add`` accumulates the sums
    of the 3-column normal equations; ``solve`` iterates w = argmin for c, c = |w|^2 (a
    contraction while |w| < v_g), so the constraint holds (with c free the first straight
    leg has a whole family of exact solutions). It returns the wind (speed, direction
    towards) and its standard deviation; the latter stays large until the heading has
    changed enough for the cross-track wind to be observable.
    """

    def __init__(self) -> None:
        self.ata = np.zeros((3, 3))
        self.atb = np.zeros(3)
        self.btb = 0.0
        self.n = 0

    def add(self, v_pitot: float, a: float, v_g: float, psi_g: float) -> None:
        row = np.array([-2.0 * v_g * math.cos(psi_g), -2.0 * v_g * math.sin(psi_g), 1.0])
        b = (v_pitot / a) ** 2 - v_g * v_g
        self.ata += np.outer(row, row)
        self.atb += row * b
        self.btb += b * b
        self.n += 1

    def solve(self, iterations: int = 30, min_spread: float = 0.1) -> tuple[float, float, float] | None:
        """(v_w, psi_w, sigma_w), or None until the headings are spread: the smaller eigenvalue
        of sum(v_g v_g^T) over its trace must exceed ``min_spread`` (0.5 for a full circle;
        gusty samples are correlated, so sigma_w alone is optimistic on a straight leg)."""
        if self.n < 10:
            return None
        m = self.ata[:2, :2]
        tr = float(m[0, 0] + m[1, 1])
        if tr <= 0.0 or float(np.linalg.eigvalsh(m)[0]) / tr < min_spread:
            return None
        try:
            inv = np.linalg.inv(m)
        except np.linalg.LinAlgError:
            return None
        s1 = self.ata[:2, 2]  # sum of the first two columns
        sb1 = self.atb[:2]
        c = 0.0
        w = inv @ sb1
        for _ in range(iterations):
            w = inv @ (sb1 - c * s1)
            c = float(w @ w)
        # residual sum of squares of b - c - row . w from the accumulated sums
        sb, n = self.atb[2], float(self.n)
        rss = (self.btb - 2 * c * sb - 2 * float(w @ sb1) + n * c * c + 2 * c * float(w @ s1)
               + float(w @ m @ w))
        var = max(rss, 0.0) / max(self.n - 2, 1)
        sigma_w = math.sqrt(max(var * (inv[0, 0] + inv[1, 1]), 0.0))
        wn, we = float(w[0]), float(w[1])
        return math.hypot(wn, we), math.atan2(we, wn), sigma_w
