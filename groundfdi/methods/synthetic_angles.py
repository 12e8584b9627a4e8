"""Synthetic angle of attack and sideslip: the vanes against the lift, the side force and the
flight path (issue 17), a second residual generator beside the ATS-UKF.

Symbols: qbar = rho V^2 / 2 dynamic pressure (V true airspeed), f = (f_x, f_y, f_z) body specific
force (accelerometers), (p, q, r) body rates, (phi, theta) roll and pitch, v_d GPS down velocity,
gamma = asin(-v_d / V) the flight path against the air mass (no vertical wind).

**Lift and side force.** The aircraft's own response to the air it flies in is in its
accelerometers. The linear aerodynamics of the clean configuration,
``m (-f_z) = qbar S (C_L0 + C_La alpha)`` and ``m f_y = qbar S C_Yb beta``, give alpha and beta
from f and qbar. A vane does not read the angle at the c.g.: up-wash and alignment scale and
shift it, a boom at (x, y, z) adds (p y - q x) / V and (r x - p z) / V. So the reading the
airframe should give is linear in a few regressors:

    alpha_lift = a_0 + a_1 x_L + a_2 p / V + a_3 q / V + a_4 x_L^2,     x_L = -f_z / qbar
    beta_side  = b_0 + b_1 x_Y + b_2 r / V + b_3 p / V + b_4 x_Y x_L,   x_Y = f_y / qbar

with (a, b) fitted per airframe by least squares on fault-free flights (``groundfdi calibrate
--pipeline airdata``; a_1 = m / (S C_La), b_1 = m / (S C_Yb): a fitted, not a published, model of
the standard model-based AoA monitor of transport aircraft). The quadratic a_4 is the lift
curve's bend and whatever else grows with the lift coefficient (the normal force's drag share
``C_D sin alpha``, a pitot that reads low at high alpha so that qbar is low): on the field
flights' climbs (low speed, high alpha, full power) the linear model left +0.35 deg that
a_4 takes out, and a throttle term took out nothing (docs/airdata.md). b_4 is the side-force
slope's change with the lift: at sideslip the lift tilts with the air velocity, the side force
is ``qbar S beta (C_Yb - C_D + C_L tan alpha)``. A gust changes alpha and the lift
together, so ``vane - alpha_lift`` does not carry the turbulence that the kinematic model's
innovations do; a vane fault moves it by the fault itself.

**Flight path.** What the lift cannot tell from a vane fault is a change of configuration
(flaps, a store, an iced wing: the same vane reading at another lift). The attitude and the GPS
flight path give alpha without any aerodynamics, from
``sin gamma = cos a cos b sin theta - (sin phi sin b + cos phi sin a cos b) cos theta``
solved for a = alpha_path; a vertical gust moves it (w_g / V), a configuration change does not.
The vane model is the same form, ``alpha_kin = k_0 + k_1 alpha_path + k_2 p / V + k_3 q / V``
(k_4 = 0: the geometry is linear; a quadratic fitted by the instruments on a narrow range of
alpha bent the slope and flagged a flap change in the seeded tests).

**Decision.** Each residual (vane minus its model) is low-passed (first order: vibration and vane
noise out, ``tau_s`` lift, ``tau_path_s`` flight path) and taken against a slow baseline
(first order ``baseline_tau_s``, frozen while flagged: fuel burn, a density error, not a fault
that comes within seconds): the deviations d_lift, d_path. The sideslip vane is flagged while
``|d_side| > T_beta(qbar)``. The AoA vane is flagged while ``|d_lift| > T_alpha(qbar)`` **and** the flight
path agrees that the vane, not the aircraft, changed: the hypothesis "vane off by d_lift" (d_path
~ d_lift) explains d_path better than "configuration changed" (d_path ~ 0) by a log-likelihood
ratio ``(d_path^2 - (d_path - d_lift)^2) / (2 sigma_path^2) > margin``, sigma_path the fault-free
spread of d_path, and it explains it at all, ``|d_path - d_lift| < fit_z sigma_path`` (a strong
vertical gust moves d_path far from both).

**Thresholds that follow the dynamic pressure.** The accelerometers' noise and the forces the
models miss are forces; the angle they make is force / qbar. So the lift and side-force
deviations spread as ``sigma(qbar)^2 = sigma_0^2 + (c / qbar)^2`` (vane noise and angle-model
error, then the force part): on a field flight (highwing600) the smoothed side-force residual
was 0.04-0.05 m/s^2 at every speed, 0.4 deg at the climb's 370 Pa and 0.2 deg in cruise. A constant T sized
on the calibration climbs is blind in cruise and still short in a held-out climb; the threshold
is ``T_i(qbar) = T_i sqrt(1 + (q_i / qbar)^2)``, q_i = c_i / sigma_0,i the knee below which the
force part dominates (``calibrate`` fits both).

**Envelope.** The lift model is not trusted where it was not fitted towards the stall: no AoA
flag while the smoothed x_L = -f_z / qbar is above the calibration flights' range (``lift_range``:
a climb slower or heavier than theirs; a tuning climb 5 % beyond it had a 2.8 deg lift
deviation). Below the range (faster, lighter) the model goes on along its tangent and the
test stays on: a two-sided hold blocked a drift on a leg flown faster than a short calibration
flight's.

A gust (d_lift ~ 0), a flap change (d_path ~ 0) and a pitot fault (it scales qbar, so d_lift
moves but d_path does not) are none of them an AoA fault.

Limits (docs/airdata.md): the elevator's and rudder's own lift and side force and the
propeller's slipstream are not regressors (telemetry seldom carries the surfaces; a throttle
term took nothing out of the field flights' residuals, whose simulator has no slipstream);
without a fresh GPS down velocity, or outside the lift envelope, the AoA test is off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

N_COEF = 5
N_COEF_LINEAR = 4  # the first version's models (12 coefficients), read with a_4 = k_4 = b_4 = 0
MIN_QBAR = 50.0  # Pa (9 m/s at sea level): the ratio f / qbar is not formed below it


def flight_path_alpha(theta: np.ndarray | float, phi: np.ndarray | float, beta: np.ndarray | float,
                      vd: np.ndarray | float, v: np.ndarray | float) -> np.ndarray:
    """alpha from attitude, sideslip and the flight path gamma = asin(-v_d / V) (module docstring):
    A cos a - B sin a = sin gamma + sin phi sin b cos theta with A = cos b sin theta,
    B = cos phi cos b cos theta, i.e. R cos(a + delta) = rhs, R = hypot(A, B), delta = atan2(B, A)."""
    theta, phi, beta, vd, v = (np.asarray(x, float) for x in (theta, phi, beta, vd, v))
    sg = np.clip(-vd / np.maximum(v, 1.0), -1.0, 1.0)
    cb = np.cos(beta)
    a = cb * np.sin(theta)
    b = np.cos(phi) * cb * np.cos(theta)
    rhs = sg + np.sin(phi) * np.sin(beta) * np.cos(theta)
    big_r = np.hypot(a, b)
    return np.arccos(np.clip(rhs / np.maximum(big_r, 1e-9), -1.0, 1.0)) - np.arctan2(b, a)


def regressors(fy: np.ndarray | float, fz: np.ndarray | float, p: np.ndarray | float,
               q: np.ndarray | float, r: np.ndarray | float, v: np.ndarray | float,
               qbar: np.ndarray | float, alpha_path: np.ndarray | float,
               envelope: np.ndarray | None = None) -> np.ndarray:
    """Rows of the three vane models (one formula for the pipeline and the calibration): (n, 3, 5)
    for [lift, path, side], each row [1, x, rate_1 / V, rate_2 / V, quadratic] (module docstring).
    ``envelope`` (2, 2): the [lo, hi] of x_L and alpha_path the models were fitted in; outside
    the first the quadratic columns go on along their tangent at the edge, so that a model fitted on a
    narrow range (where x^2 is nearly a line in x and its coefficient ill-determined) is used
    outside it by its slope there, not by its curvature."""
    fy, fz, p, q, r, v, qbar, ap = (np.atleast_1d(np.asarray(x, float))
                                    for x in (fy, fz, p, q, r, v, qbar, alpha_path))
    qb = np.maximum(qbar, MIN_QBAR)
    vv = np.maximum(v, 1.0)
    one = np.ones_like(qb)
    pv, qv, rv = p / vv, q / vv, r / vv
    xl, xy = -fz / qb, fy / qb
    el = xl if envelope is None else np.clip(xl, *envelope[0])
    lift = np.stack([one, xl, pv, qv, el * (2.0 * xl - el)], axis=-1)  # x^2 inside, the tangent outside
    path = np.stack([one, ap, pv, qv, np.zeros_like(ap)], axis=-1)  # linear (module docstring)
    side = np.stack([one, xy, rv, pv, xy * el], axis=-1)
    return np.stack([lift, path, side], axis=1)


NOISY = [1, 4]  # the columns that carry the accelerometer noise: x and the quadratic


def noise_moments(var: np.ndarray, x_lift: np.ndarray) -> np.ndarray:
    """(3, 2, 2) summed covariance of the accelerometer noise e (per-sample variance ``var``) in
    the ``NOISY`` columns, to first order: lift [x, x^2] gets [e, 2 x e], side [x_Y, x_Y x_L]
    gets [e, x_L e] (the lift's own noise in x_Y x_L is x_Y e, with x_Y ~ 0: left), the flight
    path none."""
    var, x = np.asarray(var, float), np.asarray(x_lift, float)
    v, vx, vxx = var.sum(), var @ x, var @ (x * x)
    return np.array([[[v, 2 * vx], [2 * vx, 4 * vxx]], np.zeros((2, 2)), [[v, vx], [vx, vxx]]])


def solve_models(xx: np.ndarray, xy: np.ndarray, noise: np.ndarray, zx: np.ndarray, zy: np.ndarray) -> np.ndarray:
    """Coefficients (3, 5) [lift, path, side] from pooled sums over fault-free samples: per model
    X^T X ``xx`` (3, 5, 5) and X^T y ``xy`` (3, 5), the summed covariance ``noise`` (3, 2, 2)
    of the accelerometer noise in the ``NOISY`` columns (``noise_moments``), and for the flight
    path Z^T X ``zx`` (5, 5), Z^T y ``zy`` (5,) with Z the lift rows.

    Lift and side force: least squares corrected for errors in variables (``noise`` off the
    noisy columns' block: the accelerometer noise in f / qbar would flatten the slopes, and in
    a narrow range of x, where the quadratic column is nearly x itself, an uncorrected noise
    share in one of them and not the other turns the pair into nonsense). Flight path:
    instrumental variables with the lift rows as instruments, ``(Z^T X)^-1 Z^T y``: a vertical gust
    is in alpha_path and not in the vane nor in the lift, so plain least squares would flatten
    its slope by the gusts' share; the lift follows the air-relative alpha as the vane does."""
    out = np.empty((3, N_COEF))
    for k in (0, 2):
        a = xx[k].copy()
        a[np.ix_(NOISY, NOISY)] -= noise[k]
        out[k] = np.linalg.lstsq(a, xy[k], rcond=None)[0]
    out[1] = np.linalg.lstsq(zx, zy, rcond=None)[0]  # the zero column k_4: 0 (minimum norm)
    return out


def as_coefficients(coef: np.ndarray | list[float]) -> np.ndarray:
    """(3, N_COEF) from 15 values, or from the first version's 12 (linear: the quadratic terms 0)."""
    c = np.asarray(coef, float).ravel()
    if c.size == 3 * N_COEF_LINEAR:
        return np.hstack([c.reshape(3, N_COEF_LINEAR), np.zeros((3, N_COEF - N_COEF_LINEAR))])
    return c.reshape(3, N_COEF)


def threshold_at(threshold: float, knee: float, qbar: float) -> float:
    """T(qbar) = T sqrt(1 + (q_knee / qbar)^2) (module docstring)."""
    return threshold * math.hypot(1.0, knee / max(qbar, MIN_QBAR))


def likelihood_margin(d_lift: np.ndarray | float, d_path: np.ndarray | float,
                      sigma_path: float) -> np.ndarray:
    """Log-likelihood ratio of "the vane is off by d_lift" over "the configuration changed" given
    the flight-path deviation: (d_path^2 - (d_path - d_lift)^2) / (2 sigma_path^2)."""
    d_lift, d_path = np.asarray(d_lift, float), np.asarray(d_path, float)
    return (d_path * d_path - (d_path - d_lift) ** 2) / (2.0 * sigma_path * sigma_path)


@dataclass
class SyntheticConfig:
    """The decision's numbers (``[pipelines.airdata] synthetic_*``; module docstring)."""

    threshold: tuple[float, float] = (0.0175, 0.0175)  # T_alpha, T_beta [rad] (at high qbar)
    knee: tuple[float, float] = (0.0, 0.0)  # q_alpha, q_beta: below it the force part dominates [Pa]
    sigma_path: float = 0.01  # fault-free spread of d_path [rad]
    margin: float = 2.0  # log-likelihood ratio of "the vane" over "the configuration"
    fit_z: float = 3.0  # and |d_path - d_lift| within fit_z sigma_path
    tau_s: float = 0.5  # low-pass of the lift and side-force residuals [s]
    tau_path_s: float = 2.0  # low-pass of the flight-path residual [s]
    baseline_tau_s: float = 120.0  # slow baseline [s]
    rebase_tau_s: float = 5.0  # the lift baseline while the flight path says "configuration" [s]
    settle_s: float = 20.0  # no flag this long after a (re)start: the filters settle, lift-off passes [s]
    lift_range: tuple[float, float] = (-math.inf, math.inf)  # x_L of the calibration flights (the envelope)


class SyntheticAngleMonitor:
    """The three low-passed, baselined residuals and the two vane flags (module docstring).

    The models are linear, so the low-passed residual is the low-passed reading minus the model
    of the low-passed regressors: the filter runs on the readings and the rows (``smooth``), and
    ``calibrate`` fits the coefficients on the same smoothed columns, so the engine vibration on
    the accelerometers is out of the regressors too and does not flatten the fitted slopes
    (errors in variables). While the flight path contradicts the lift (log-likelihood ratio below
    ``-margin``: flaps, a store, the lift model's offset changed, not the vane) the lift baseline
    follows within ``rebase_tau_s``; no flag is raised in the first ``settle_s`` after a start."""

    def __init__(self, coef: np.ndarray | None, config: SyntheticConfig) -> None:
        self.coef = None if coef is None else as_coefficients(coef)
        self.cfg = config
        self.tau = np.array([config.tau_s, config.tau_path_s, config.tau_s])
        self.reset()

    def reset(self) -> None:
        """Forget the filters (the air-data filter restarted); the baseline starts at 0, the model."""
        self._t = math.nan
        self._t0 = math.nan
        self._dt = 0.0
        self.y = np.zeros(3)  # smoothed [alpha, alpha, beta] readings (per model's time constant)
        self.rows = np.zeros((3, N_COEF))  # smoothed regressors
        self.baseline = np.zeros(3)
        self.deviation = np.zeros(3)  # d_lift, d_path, d_side
        self.flags = np.zeros(2, dtype=bool)  # aoa, sideslip
        self.llr = 0.0
        self.limits = np.array(self.cfg.threshold, float)  # T_alpha(qbar), T_beta(qbar) of the last sample
        self.gate = False  # the flight path supports "the AoA vane is off by d_lift"
        self.inside = True  # the smoothed x_L not above the calibration flights' range

    @property
    def armed(self) -> bool:
        """``settle_s`` have passed since the first sample after a (re)start."""
        return self._t - self._t0 >= self.cfg.settle_s

    def smooth(self, t: float, alpha_m: float, beta_m: float, rows: np.ndarray, path_ok: bool) -> bool:
        """Low-pass the readings and the rows (``rows`` (3, 5) from ``regressors``; the flight-path
        row held while ``path_ok`` is false: no fresh GPS down velocity); False if the sample was
        not used (not finite, not later than the last)."""
        y = np.array([alpha_m, alpha_m, beta_m])
        if not path_ok:
            rows = rows.copy()
            rows[1] = self.rows[1]
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(rows))):
            return False
        if self._t != self._t:
            self._t = self._t0 = t
            self.y, self.rows = y, rows.copy()
            return True
        dt = t - self._t
        if dt <= 0:
            return False
        self._t, self._dt = t, dt
        k = 1.0 - np.exp(-dt / self.tau)
        self.y = self.y + k * (y - self.y)
        self.rows = self.rows + k[:, None] * (rows - self.rows)
        return True

    def regressor_noise(self, sigma_accel: float, qbar: float) -> float:
        """Variance of the accelerometer noise in the smoothed f / qbar regressors: white noise
        of ``sigma_accel`` through the first-order filter of gain k has variance
        sigma^2 k / (2 - k) (k of the last sample interval, 0 before it)."""
        k = 1.0 - math.exp(-self._dt / self.tau[0]) if self._dt > 0 else 0.0
        return sigma_accel * sigma_accel * k / (2.0 - k) / max(qbar, MIN_QBAR) ** 2

    def update(self, t: float, alpha_m: float, beta_m: float, rows: np.ndarray, path_ok: bool,
               qbar: float = math.inf) -> np.ndarray:
        """Add the sample at ``t`` (dynamic pressure ``qbar`` for the thresholds); returns the
        flags [aoa, sideslip] (a new array)."""
        c = self.cfg
        t_prev = self._t
        if not self.smooth(t, alpha_m, beta_m, rows, path_ok) or t_prev != t_prev or self.coef is None:
            return self.flags.copy()
        d = self.y - np.einsum("kj,kj->k", self.rows, self.coef) - self.baseline
        self.deviation = d
        self.llr = float(likelihood_margin(d[0], d[1], c.sigma_path))
        self.gate = bool(path_ok and self.llr > c.margin and abs(d[1] - d[0]) < c.fit_z * c.sigma_path)
        armed = self.armed
        self.inside = bool(self.rows[0, 1] <= c.lift_range[1])
        lim = self.limits = np.array([threshold_at(c.threshold[i], c.knee[i], qbar) for i in (0, 1)])
        self.flags = np.array([armed and self.inside and self.gate and abs(d[0]) > lim[0],
                               armed and abs(d[2]) > lim[1]])
        dt = t - t_prev
        kb = 1.0 - math.exp(-dt / c.baseline_tau_s)
        k_lift = 1.0 - math.exp(-dt / c.rebase_tau_s) if path_ok and self.llr < -c.margin else kb
        rate = np.array([0.0 if self.flags[0] else k_lift, 0.0 if self.flags[0] else kb,
                         0.0 if self.flags[1] else kb])
        self.baseline = self.baseline + rate * d
        return self.flags.copy()
