"""Kinematic air-data model of Lu et al. (2016), "Adaptive three-step Kalman filter for air
data sensor fault detection and diagnosis", eqs. (1)-(26) and (68)-(70).

State, input, output (eqs. 3-5)::

    x   = [V, alpha, beta, phi, theta, psi]        true airspeed [m/s], AoA, sideslip, Euler [rad]
    u_m = [Ax, Ay, Az, p, q, r]                    IMU specific force, body FRD [m/s^2] (about -g
                                                   on z level), body rates [rad/s]; u_m = u + w
    y   = [V_m, alpha_m, beta_m, phi_m, theta_m, psi_m]

The model is driven by the measured IMU (not by aerodynamics), so it holds for any airframe:
``x' = f(x, u_m - w)`` (eqs. 12-17) with ``w`` the IMU noise (eq. 6). Linearising in ``w`` gives
the noise distribution ``G(x) = -df/du`` of eq. (1)/(18), so that the discrete process noise of
one interval ``dt`` is ``Q_d ~ G Q G^T dt`` (text under eq. 39). Eq. (13) of the paper prints a
gravity term twice and row 1 of (18) has ``-sin(alpha)cos(beta)`` where ``dV'/dw_Ay = -sin(beta)``
(DESIGN.md errata); both are derived here from the model and tested numerically.

All functions take the state as an array of shape ``(6,)`` or ``(6, n)`` (``n`` sigma points
as columns), so one call propagates every sigma point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..atmosphere import G0  # standard gravity g of eqs. (12)-(14)

STATE_NAMES = ("V", "alpha", "beta", "phi", "theta", "psi")
INPUT_NAMES = ("ax", "ay", "az", "p", "q", "r")
#: number of states L, and of faulty air-data outputs p (eqs. 8, 26)
L_STATES = 6
P_FAULTS = 3
#: output fault distribution F = [I_3 0_3x3]^T (eq. 26)
F_FAULT = np.vstack([np.eye(P_FAULTS), np.zeros((L_STATES - P_FAULTS, P_FAULTS))])


def f_kin(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Kinematic model x' = f(x, u), eqs. (12)-(17) with w = 0 and erratum (13) applied.

    ``x``: (6,) or (6, n) state ``[V, alpha, beta, phi, theta, psi]``; ``u``: (6,)
    ``[Ax, Ay, Az, p, q, r]``. With the gravity vector in body axes
    ``g_b = g [-sin(theta), sin(phi) cos(theta), cos(phi) cos(theta)]`` and ``F = A + g_b``
    (the kinematic acceleration)::

        V'     =  Fx ca cb + Fy sb + Fz sa cb                                   (12)
        alpha' = (-Fx sa + Fz ca) / (V cb) + q - (p ca + r sa) tan(beta)        (13)
        beta'  = (-Fx ca sb + Fy cb - Fz sa sb) / V + p sa - r ca               (14)
        phi'   = p + (q sin(phi) + r cos(phi)) tan(theta)                       (15)
        theta' = q cos(phi) - r sin(phi)                                        (16)
        psi'   = (q sin(phi) + r cos(phi)) / cos(theta)                         (17)

    (ca = cos(alpha), sb = sin(beta), ...).
    """
    V = x[0]
    s = np.sin(x[1:5])
    c = np.cos(x[1:5])
    sa, sb, sp, st = s
    ca, cb, cp, ct = c
    ax, ay, az, p, q, r = u.tolist()  # Python floats: cheaper than numpy scalars here
    gct = G0 * ct
    Fx = ax - G0 * st
    Fy = ay + gct * sp
    Fz = az + gct * cp
    Fx_ca = Fx * ca
    Fz_sa = Fz * sa
    qs_rc = q * sp + r * cp
    out = np.empty_like(x)
    out[0] = (Fx_ca + Fz_sa) * cb + Fy * sb
    out[1] = ((Fz * ca - Fx * sa) / V - (p * ca + r * sa) * sb) / cb + q
    out[2] = (Fy * cb - (Fx_ca + Fz_sa) * sb) / V + p * sa - r * ca
    out[3] = p + qs_rc * st / ct
    out[4] = q * cp - r * sp
    out[5] = qs_rc / ct
    return out


def noise_matrix(x: np.ndarray) -> np.ndarray:
    """G(x) of eq. (1), = -df/du (the IMU noise enters as u_m - w), eq. (18) corrected.

    Rows V, alpha, beta, phi, theta, psi; columns w_Ax, w_Ay, w_Az, w_p, w_q, w_r::

        [-ca cb,       -sb,     -sa cb,       0,      0,        0     ]
        [ sa/(V cb),    0,      -ca/(V cb),   ca tb, -1,        sa tb ]
        [ ca sb/V,     -cb/V,    sa sb/V,    -sa,     0,        ca    ]
        [ 0, 0, 0,                           -1,     -sp tt,   -cp tt ]
        [ 0, 0, 0,                            0,     -cp,       sp    ]
        [ 0, 0, 0,                            0,     -sp/ct,   -cp/ct ]

    (tb = tan(beta), tt = tan(theta)). Row 1 column 2 is ``-sin(beta)``; the paper prints
    ``-sin(alpha)cos(beta)`` (DESIGN.md errata).
    """
    V, a, b, phi, th = x[:5].tolist()
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
    tb, tt = sb / cb, st / ct
    return np.array(
        [
            [-ca * cb, -sb, -sa * cb, 0.0, 0.0, 0.0],
            [sa / (V * cb), 0.0, -ca / (V * cb), ca * tb, -1.0, sa * tb],
            [ca * sb / V, -cb / V, sa * sb / V, -sa, 0.0, ca],
            [0.0, 0.0, 0.0, -1.0, -sp * tt, -cp * tt],
            [0.0, 0.0, 0.0, 0.0, -cp, sp],
            [0.0, 0.0, 0.0, 0.0, -sp / ct, -cp / ct],
        ]
    )


def propagate(x: np.ndarray, u0: np.ndarray, u1: np.ndarray, dt: float, method: str = "heun") -> np.ndarray:
    """Integral of eq. (32): x(t_k) = x(t_{k-1}) + int f(x, u(t)) dt over the interval ``dt``.

    The IMU input is taken linear between the samples ``u0`` (at t_{k-1}) and ``u1`` (at t_k),
    a first-order hold. ``heun``: the explicit trapezoid rule (2 evaluations of f, error
    O(dt^3) per step); ``rk4``: classical Runge-Kutta (4 evaluations, O(dt^5)), the reference.
    """
    if method == "heun":
        k1 = f_kin(x, u0)
        k2 = f_kin(x + dt * k1, u1)
        return x + 0.5 * dt * (k1 + k2)
    if method == "rk4":
        um = 0.5 * (u0 + u1)
        k1 = f_kin(x, u0)
        k2 = f_kin(x + 0.5 * dt * k1, um)
        k3 = f_kin(x + 0.5 * dt * k2, um)
        k4 = f_kin(x + dt * k3, u1)
        return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    raise ValueError(f"unknown integration method {method!r} (heun, rk4)")


@dataclass(frozen=True)
class VaneModel:
    """Real-life air-data measurement model, eqs. (68)-(70) (vanes on a nose boom).

    ``alpha_m = c_alpha0 + (1 + c_up) alpha + x_alpha q / V - y_alpha p / V`` (69) + y term
    ``beta_m  = c_beta0 + (1 + c_si) beta - x_beta r / V + z_beta p / V`` (70)

    ``c_alpha0``, ``c_beta0``: vane offsets [rad]; ``c_up``, ``c_si``: up-wash and side-wash
    factors; ``x_alpha``, ``x_beta``, ``z_beta``: vane position terms [m] with the paper's signs.
    From the velocity of the vane point, v + omega x r_vane, a vane at body FRD position
    (x_v, 0, z_v) sees alpha - x_v q / V and beta + (x_v r - z_v p) / V to first order, so the
    paper's terms are ``x_alpha = x_beta = -x_v`` and ``z_beta = -z_v``: the centre of gravity's
    position seen from the vane (a nose-boom vane ahead of the c.g. has negative ``x_alpha``).
    ``y_alpha`` (our addition, issue 17; 0 = the paper's nose boom): a vane off the symmetry plane
    at y_v (a wing-tip boom) also sees the roll rate, alpha + y_v p / V; ``y_alpha = -y_v`` in
    the same convention (a right wing-tip boom has negative ``y_alpha``).
    Eq. (68): the airspeed sensor reads V (no correction).
    """

    c_alpha0: float = 0.0
    c_up: float = 0.0
    x_alpha: float = 0.0
    c_beta0: float = 0.0
    c_si: float = 0.0
    x_beta: float = 0.0
    z_beta: float = 0.0
    y_alpha: float = 0.0


def measure(x: np.ndarray, u: np.ndarray, vane: VaneModel | None = None) -> np.ndarray:
    """Fault-free noise-free output h(x, u_m): eqs. (19)-(24) (``vane`` None: y = x), or the
    real-life model (68)-(73) with ``vane``. ``x`` (6,) or (6, n); ``u`` (6,) gives p, q, r."""
    if vane is None:
        return x
    y = x.copy()
    inv_v = 1.0 / x[0]
    p, q, r = u[3], u[4], u[5]
    y[1] = vane.c_alpha0 + (1.0 + vane.c_up) * x[1] + (vane.x_alpha * q - vane.y_alpha * p) * inv_v
    y[2] = vane.c_beta0 + (1.0 + vane.c_si) * x[2] + (vane.z_beta * p - vane.x_beta * r) * inv_v
    return y


def trim_inputs(x: np.ndarray) -> np.ndarray:
    """IMU reading of steady straight flight at state ``x`` (no rotation, no acceleration):
    the specific force is minus gravity in body axes. Makes every derivative (12)-(17) zero."""
    phi, th = float(x[3]), float(x[4])
    return np.array(
        [G0 * np.sin(th), -G0 * np.sin(phi) * np.cos(th), -G0 * np.cos(phi) * np.cos(th), 0.0, 0.0, 0.0]
    )


def wrap_pi(a: np.ndarray | float) -> np.ndarray | float:
    """Angle wrapped into [-pi, pi) (for the yaw innovation)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi
