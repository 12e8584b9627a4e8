"""Adaptive thrust observer of Hansen & Blanke, Section VI, eqs. (1)-(4), (28)-(37), (63).

Symbols (each once):
    u       forward airspeed (body x) [m/s]; measured by the pitot, u = v_pitot (25)
    u_hat   its observer estimate [m/s]
    n       engine / propeller speed [rev/s]
    rho     air density [kg/m^3]
    d_p     propeller diameter [m]
    m       mass [kg], S reference wing area [m^2], g gravity [m/s^2]
    theta   pitch angle [rad]; alpha angle of attack [rad] (two-parameter form only)
    F_T     thrust [N], bilinear in n and u (3):  F_T = T_nn n^2 + T_nu n u,
            from the linear thrust coefficient k_T = k_T0 + k_T1 J, J = u/(n d_p) (4),
            so T_nn = k_T0 rho d_p^4 and T_nu = k_T1 rho d_p^3
    F_Ax    aerodynamic x force, modelled as (28) F_Ax = 1/2 rho S u^2 (Th_uu + Th_uua alpha),
            or the one-parameter (29) with Th_uua = 0
    F_1     = rho S u^2 / (2 m) and F_2 = F_1 alpha (31)
    L       observer gain [1/s]
    k_th    adaptation gain of (33) [s^3/m^2]; the paper uses 1 and disregards units

Observer (32)/(36), with the adaptation law (33):

    du_hat/dt   = -g sin(theta) + (T_nn n^2 + T_nu n u_hat)/m
                  + F_1(u_hat) Th_uu + F_2(u_hat) Th_uua + L (v_pitot - u_hat)
    dTh_uu/dt   = k_th F_1(u_hat) (v_pitot - u_hat)
    dTh_uua/dt  = k_th F_2(u_hat) (v_pitot - u_hat)

It is discretised with classical RK4 over the sample interval actually received,
inputs held over the interval. R2 is the innovation v_pitot - u_hat of the predicted
estimate (before this sample's correction enters). While ``frozen`` (adaptation halt,
Section VIII) the parameters stay fixed. With ``open_loop_when_frozen`` (the paper) the L
term is dropped too, so u_hat runs open loop on the thrust model and R3 = a_hat D_hat -
u_hat (38, corrected) no longer depends on the pitot; without it the L term stays and a
constant pitot bias b reaches R2 as lambda/(L + lambda) b, lambda = -d(du/dt)/du the
model's own damping (``damping``), with no open-loop drift of the model. The
parameters are projected onto |Th| <= theta_max, the bound the stability proof
(Appendix B) assumes.

``alpha_input`` (not in the paper): (28)'s angle-of-attack term with a *calibrated* Th_uua,
not adapted, evaluated at the measured airspeed, F_1(v_pitot) Th_uua alpha: an input to the
observer like the gravity term, so it adds nothing to the gain bound (63) (the adapted form's
F_2(u_hat) Th_uua does). A light aircraft's C_x = C_L sin(alpha) - C_D cos(alpha) goes from
-0.04 in cruise to +0.2 in a slow climb at 15 deg (docs/airspeed.md): one Th_uu cannot hold both.

Gain bound (63): with gamma_1 = rho S u_max / m the Lipschitz constant of F_1 (51),

    L >= max(T_nu n, 0)/m + gamma_1 max|Th_uu| + gamma_2 max|Th_uua|,   n in [0, n_max].

The paper writes T_nu n_max / m; since T_nu < 0 for a real propeller (thrust drops with
advance ratio) the worst case over n in [0, n_max] is n = 0 and the term vanishes. The
maximum is taken over n here so the bound is also right for T_nu > 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..atmosphere import G0


@dataclass
class ThrustModel:
    """Airframe and propeller constants of (1)-(4), (28)-(31): the one place the propulsion and
    drag model is written (the observer, R5, the gain bound and the steady airspeed call it)."""

    mass: float  # m [kg]
    wing_area: float  # S [m^2]
    prop_diameter: float  # d_p [m]
    k_t0: float  # k_T0, thrust coefficient at J = 0
    k_t1: float  # k_T1, slope dk_T/dJ (negative)

    def __post_init__(self) -> None:
        d = self.prop_diameter
        self._nn = self.k_t0 * d**4  # T_nn / rho (4)
        self._nu = self.k_t1 * d**3  # T_nu / rho (4)

    def t_nn(self, rho: float) -> float:
        return self._nn * rho

    def t_nu(self, rho: float) -> float:
        return self._nu * rho

    def thrust(self, n: float, u: float, rho: float) -> float:
        """F_T of (3) with T_nn, T_nu from (4) [N]."""
        return (self._nn * n * n + self._nu * n * u) * rho

    def polynomial(self, n: float, rho: float) -> tuple[float, float, float]:
        """(p0, p1, p2) of the specific force (F_T + F_Ax)/m = p0 + p1 u + p2 c_x u^2 of (3), (28):
        p0 = T_nn n^2 / m, p1 = T_nu n / m, p2 u^2 = F_1 = rho S u^2 / (2 m) (31); c_x = Th_uu + Th_uua alpha."""
        m = self.mass
        return self.t_nn(rho) * n * n / m, self.t_nu(rho) * n / m, rho * self.wing_area / (2.0 * m)

    @staticmethod
    def force(poly: tuple[float, float, float], u: float, c_x: float) -> float:
        """The specific force at airspeed u from ``polynomial`` (the observer's RK4 stages reuse one)."""
        return poly[0] + poly[1] * u + poly[2] * u * u * c_x

    def f1(self, u: float, rho: float) -> float:
        """F_1 = rho S u^2 / (2 m) of (31) [m/s^2 per unit drag coefficient]."""
        return self.polynomial(0.0, rho)[2] * u * u

    def specific_force(self, u: float, n: float, rho: float, c_x: float) -> float:
        """The body-x specific force the model expects at airspeed u [m/s^2] (what an accelerometer
        along body x measures; no gravity in it)."""
        return self.force(self.polynomial(n, rho), u, c_x)

    def acceleration(self, u: float, n: float, sin_pitch: float, rho: float, c_x: float) -> float:
        """du/dt of the model (36) without the gain term [m/s^2]."""
        return self.specific_force(u, n, rho, c_x) - G0 * sin_pitch

    def damping(self, u: float, n: float, rho: float, c_x: float) -> float:
        """lambda = -d(du/dt)/du of the model at u [1/s]: -(p1 + 2 p2 c_x u)."""
        _, p1, p2 = self.polynomial(n, rho)
        return -(p1 + 2.0 * p2 * c_x * u)

    def steady_airspeed(self, theta_uu: float, n: float, pitch: float, rho: float) -> float:
        """u that makes du/dt = 0 in (36) without the gain term (model airspeed, pitot-free).

        Solves A u^2 + B u + C = 0 with A = p2 Th_uu, B = p1, C = p0 - g sin(theta) of
        ``polynomial``; returns the positive root (nan if none).
        """
        p0, b, p2 = self.polynomial(n, rho)
        a = p2 * theta_uu
        c = p0 - G0 * math.sin(pitch)
        if abs(a) < 1e-12:
            return -c / b if b != 0.0 else math.nan
        disc = b * b - 4.0 * a * c
        if disc < 0.0:
            return math.nan
        roots = [(-b - math.sqrt(disc)) / (2.0 * a), (-b + math.sqrt(disc)) / (2.0 * a)]
        pos = [r for r in roots if r > 0.0]
        return min(pos) if pos else math.nan


def gain_lower_bound(model: ThrustModel, *, rho_max: float, u_max: float, n_max: float, theta_uu_max: float,
                     theta_uua_max: float = 0.0, alpha_max: float = 0.0) -> float:
    """Smallest observer gain L [1/s] of the stability condition (63)/(64) (see module doc)."""
    gamma1 = rho_max * model.wing_area * u_max / model.mass  # (51)
    gamma2 = gamma1 * alpha_max
    propulsion = max(model.t_nu(rho_max) * n_max, 0.0) / model.mass
    return propulsion + gamma1 * theta_uu_max + gamma2 * theta_uua_max


class ThrustObserver:
    """The adaptive observer (36) (or (32)-(33) with ``two_parameter``), RK4-discretised."""

    def __init__(self, model: ThrustModel, *, gain: float, adaptation_gain: float, theta_uu: float,
                 theta_uua: float = 0.0, theta_max: float = 1.0, two_parameter: bool = False) -> None:
        self.model = model
        self.gain = gain
        self.adaptation_gain = adaptation_gain
        self.theta_max = theta_max
        self.two_parameter = two_parameter
        self.u_hat = math.nan
        self.theta_uu = theta_uu
        self.theta_uua = theta_uua
        self.frozen = False
        self.open_loop_when_frozen = True
        self.alpha_input = False  # (28)'s alpha term calibrated, at the pitot airspeed (module doc)
        self.theta_uuaa = 0.0  # with alpha_input: the calibrated alpha^2 coefficient of C_x
        self.innovation = 0.0

    def initialise(self, u: float) -> None:
        self.u_hat = u

    def initialise_from_model(self, n: float, pitch: float, rho: float) -> bool:
        """Start u_hat at the thrust-model airspeed (not the pitot, which may already be faulty)."""
        u = self.model.steady_airspeed(self.theta_uu, n, pitch, rho)
        if math.isfinite(u):
            self.u_hat = u
            return True
        return False

    def _rates(self, u: float, th1: float, th2: float, v_pitot: float, poly: tuple[float, float, float],
               gravity: float, alpha: float, closed: bool, adapt: bool) -> tuple[float, float, float]:
        du = self.model.force(poly, u, th1 + th2 * alpha) - gravity  # (36) without the gain term
        if not closed:
            return du, 0.0, 0.0
        e = v_pitot - u
        du += self.gain * e
        if not adapt:
            return du, 0.0, 0.0
        kf1e = self.adaptation_gain * poly[2] * u * u * e  # k F_1 e of (33); F_2 = F_1 alpha (31)
        return du, kf1e, (kf1e * alpha if self.two_parameter else 0.0)

    def damping(self, n: float, rho: float) -> float:
        """lambda = -d(du_hat/dt)/du_hat of the model at u_hat (without the gain term) [1/s]."""
        return self.model.damping(self.u_hat, n, rho, self.theta_uu)

    def step(self, v_pitot: float, n: float, pitch: float, rho: float, dt: float, alpha: float = 0.0) -> float:
        """Advance the observer by ``dt`` seconds with RK4; returns R2 = v_pitot - u_hat (prior)."""
        u0 = self.u_hat
        r2 = v_pitot - u0
        self.innovation = r2
        if dt <= 0.0:
            return r2
        adapt = not self.frozen
        closed = adapt or not self.open_loop_when_frozen
        if not self.two_parameter:
            alpha = 0.0
        t1, t2 = self.theta_uu, self.theta_uua
        poly = self.model.polynomial(n, rho)
        gravity = G0 * math.sin(pitch)
        if self.alpha_input:  # F_1(v_pitot) Th_uua alpha as an input (module doc); Th_uua not adapted
            gravity -= poly[2] * v_pitot * v_pitot * (t2 + self.theta_uuaa * alpha) * alpha
            alpha = 0.0
        args = (v_pitot, poly, gravity, alpha, closed, adapt)
        k1 = self._rates(u0, t1, t2, *args)
        h = 0.5 * dt
        k2 = self._rates(u0 + h * k1[0], t1 + h * k1[1], t2 + h * k1[2], *args)
        k3 = self._rates(u0 + h * k2[0], t1 + h * k2[1], t2 + h * k2[2], *args)
        k4 = self._rates(u0 + dt * k3[0], t1 + dt * k3[1], t2 + dt * k3[2], *args)
        w = dt / 6.0
        self.u_hat = u0 + w * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        if adapt:
            tm = self.theta_max
            self.theta_uu = min(max(t1 + w * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]), -tm), tm)
            if not self.alpha_input:  # a calibrated alpha term is neither adapted nor projected
                self.theta_uua = min(max(t2 + w * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]), -tm), tm)
        return r2
