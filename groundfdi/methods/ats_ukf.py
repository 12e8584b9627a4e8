"""UKF, Robust Three-Step UKF and Adaptive Three-Step UKF of Lu et al. (2016), Section III.

One filter object runs the kinematic air-data model of ``airdata_model`` and does, per step k:

1. **Time update** (30)-(39). Sigma points of ``(x_{k-1|k-1}, P_{k-1|k-1})`` (30), weights (31)
   with ``gamma_0 = alpha_0^2 (L + kappa) - L``; every sigma point integrated over the actual
   interval in one vectorised call (32); predicted mean (33) and covariance (34) with
   ``Q_d = G(x_{k|k-1}) Q G^T dt``; the 25 augmented points ``X*`` of (35) (13 propagated
   + 2L from ``x_{0,k|k-1} -/+ nu sqrt(Q_d)``, ``nu = sqrt(L + gamma_0)``) give the predicted
   output (36)-(37), ``P_xy`` (38) and ``P_yy`` (39).
2. **Fault estimation** (40)-(43): innovation ``gamma_k = y_k - y_hat_k``, unbiased
   minimum-variance fault estimate ``f_hat = N gamma`` with ``N = (F^T P_yy^-1 F)^-1 F^T P_yy^-1``
   and its covariance ``P^f = (F^T P_yy^-1 F)^-1``.
3. **Measurement update**: the RTS-UKF's (44)-(46)
   ``x = x^- + K (gamma - F f_hat)``, ``P = P^- - K (P_yy - F P^f F^T) K^T``, or the normal UKF's
   (47)-(49) ``x = x^- + K gamma``, ``P = P^- - K P_yy K^T``, ``K = P_xy P_yy^-1``.

The **ATS-UKF** (Section III C) runs the normal UKF update first (initial measurement update)
until the change of the windowed innovation covariance (64)-(66),
``C_k = 1/N sum_{j=k-N+1..k} gamma_j gamma_j^T``, ``|Delta C_ii,k| < eta_i`` for the three
air-data outputs; then FDI ``F_A,i = C_ii,k > T_i``: with no flag the UKF update and ``f_hat = 0``,
with a flag the RTS-UKF fault estimation and update; the weighted estimate is
``f_bar_i = F_A,i f_hat_i`` (67).

Choices that the paper leaves open, and why:

- **Weights of the 25 augmented points (35).** The paper (after van der Merwe) computes them "as
  (31) with L replaced by L^a = 2L" while spreading the extra points by ``nu = sqrt(L+gamma_0)``.
  With kappa = 0 that weights every non-central point by 1/(2 alpha_0^2 2L) against spreads of
  alpha_0^2 L, so the points reproduce only half of ``P_{k|k-1}`` in (38)-(39): the gain
  would act as if R were doubled. We keep ``nu`` and give every non-central point the weight
  1/(2(L+gamma_0)) of (31c), the central point the remainder (so weights sum to 1); then for a
  linear output the 25 points reproduce (33) and (34) exactly (tested), and for the nonlinear
  vane model (69)-(70) the Q points still sample how process noise acts through h. For the
  simple output model y = x the step therefore takes y_hat = x_{k|k-1}, P_xy = P_{k|k-1},
  P_yy = P_{k|k-1} + R directly (the same numbers, without the 25-point sums).
  Redrawing 13 points from ``(x_{k|k-1}, P_{k|k-1})`` (filterpy's predict) would cost a second
  Cholesky factorisation per step and discard the propagated points' higher moments.
- ``sqrt(Q_d) = G diag(sigma_w) sqrt(dt)`` is a valid square root (no factorisation).
- **Which faults the three-step update estimates.** ``fault_columns = "flagged"`` uses the
  columns of F of the sensors with ``F_A,i = 1`` (the existence condition (29) holds for any
  subset), so the healthy air-data sensors keep correcting the state; ``"all"`` is the paper's
  F = [I_3 0]^T whenever any flag is set (then, by (60), no V, alpha, beta measurement is used).
- ``|Delta C_ii|`` (not the signed change) is compared with eta: the paper's principle is that C
  is "not constant" during the initial transient, and a decreasing C is the usual case. The
  initial update also lasts at least N+1 steps, so the window holds no initial innovation when
  FDI starts.
- Measurements not renewed since the last step (a slower sensor) are left out of that step's
  update (their rows dropped), never re-used as if new.
- ``rewind_s`` (our addition, 0 = the paper): at a new flag of sensor i, the state corrections
  K[:, i] (gamma_i - f_hat_i) that its innovations made in the last ``rewind_s`` seconds are
  subtracted from the state: the part of a slowly growing fault that the UKF update absorbed
  before the detection, which the RTS-UKF would otherwise never give back (by (60) it does not
  use sensor i again) and which would bias f_hat for the rest of the fault.
- ``hold_z`` (our addition, 0 = the paper): while sensor i is flagged its measurement no longer
  corrects the state, so gamma_i keeps the fault; but the state drifts from the truth (air-mass
  motion the model does not see, IMU errors) and C_ii can fall below T_i with the fault still
  there. Then the UKF update (47)-(49) would absorb the fault into the state and it would be
  reported gone. A flag therefore stays set while the fault estimate is significant against its
  covariance: ``|mean of f_hat_i over the last N steps| > hold_z sqrt(P^f_ii)`` (the per-sample
  deviation, not divided by N: successive f_hat share the state error). A removed fault takes
  f_hat back to zero and releases the flag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .airdata_model import (
    L_STATES,
    P_FAULTS,
    VaneModel,
    measure,
    noise_matrix,
    propagate,
)

MODE_INIT, MODE_UKF, MODE_RTS = 0, 1, 2
TWO_PI = 2.0 * math.pi
ALL3 = np.ones(P_FAULTS, dtype=bool)  # all three air-data outputs measured (read only)
ALL3.flags.writeable = False
MODE_NAMES = {MODE_INIT: "initialising", MODE_UKF: "UKF", MODE_RTS: "RTS-UKF"}


@dataclass
class UkfTuning:
    """Noise levels and sigma-point parameters (Lu et al. Section III A)."""

    sigma_w: tuple[float, ...] = (1e-3, 1e-3, 1e-3, 1.8e-5, 1.8e-5, 1.8e-5)
    sigma_v: tuple[float, ...] = (0.1, 0.0018, 0.0018, 0.0018, 0.0018, 0.0018)
    alpha0: float = 0.8
    beta0: float = 2.0
    kappa: float = 0.0
    #: extra random-walk noise density on V, alpha, beta (air-mass motion) [unit/sqrt(s)]
    q_air: tuple[float, float, float] = (0.0, 0.0, 0.0)
    integrator: str = "heun"


@dataclass
class AtsConfig:
    """ATS-UKF logic (Section III C)."""

    window: int = 10  # N of (66)
    eta: tuple[float, float, float] = (5e-3, 2e-5, 2e-5)  # (65)
    threshold: tuple[float, float, float] = (0.2, 1e-4, 5e-5)  # T_i of the FDI logic
    #: "ats" (Section III C), "rts" (RTS-UKF only, Section III A), "ukf" (normal UKF only)
    variant: str = "ats"
    fault_columns: str = "flagged"  # or "all"
    #: at a new detection of sensor i, undo the state corrections its innovations made in the
    #: last ``rewind_s`` seconds (the fault leaking in before it was detected); 0 = off (paper)
    rewind_s: float = 0.0
    #: a flag stays set while the window mean of f_hat exceeds ``hold_z`` times its per-sample
    #: standard deviation sqrt(P^f_ii) (a standing fault estimated, C_ii can still fall below T);
    #: 0 = the paper (F_A,i = C_ii > T_i alone)
    hold_z: float = 0.0


@dataclass
class StepResult:
    """What one filter step produced (arrays are views owned by the filter)."""

    mode: int
    innovation: np.ndarray  # gamma_k (6,), NaN where not measured this step
    C: np.ndarray  # C_ii,k (3,) of (66)
    flags: np.ndarray  # F_A (3,) bool (a new array each step)
    f_hat: np.ndarray  # (42), 0 where not estimated
    f_bar: np.ndarray  # (67)
    f_std: np.ndarray  # sqrt(diag P^f), NaN where not estimated
    used: int = 0  # number of outputs used
    extra: dict[str, float] = field(default_factory=dict)


class AtsUkf:
    """The ATS-UKF (or, with ``variant``, the plain RTS-UKF / UKF) for the air-data model."""

    def __init__(
        self,
        tuning: UkfTuning,
        config: AtsConfig,
        x0: np.ndarray,
        P0: np.ndarray,
        vane: VaneModel | None = None,
    ) -> None:
        L = L_STATES
        self.tuning = tuning
        self.config = config
        self.vane = vane
        a2 = tuning.alpha0**2
        gam = a2 * (L + tuning.kappa) - L  # gamma_0 of (31)
        self.nu = math.sqrt(L + gam)
        wi = 1.0 / (2.0 * (L + gam))
        w0m = gam / (L + gam)  # (31a)
        w0c = w0m + (1.0 - a2 + tuning.beta0)  # (31b)
        self.wm = np.full(2 * L + 1, wi)
        self.wm[0] = w0m
        self.wc = self.wm.copy()
        self.wc[0] = w0c
        # augmented set (35), order [X_0..X_2L, X_0 - nu sqrtQ, X_0 + nu sqrtQ]: 2L more points
        # of weight wi each, taken from the central weight so that the weights sum to 1
        self.wm_a = np.full(4 * L + 1, wi)
        self.wm_a[0] = w0m - 2 * L * wi
        self.wc_a = self.wm_a.copy()
        self.wc_a[0] = w0c - 2 * L * wi
        self.sigma_w = np.asarray(tuning.sigma_w, float)
        self.R = np.diag(np.asarray(tuning.sigma_v, float) ** 2)
        self.q_air2 = np.asarray(tuning.q_air, float) ** 2
        self._q_air = bool(self.q_air2.any())
        self.x = np.asarray(x0, float).copy()
        self.P = np.asarray(P0, float).copy()
        self.u_prev: np.ndarray | None = None
        n = config.window
        self._buf = np.zeros((n, P_FAULTS))
        self._cnt = [0] * P_FAULTS  # innovations pushed, per sensor
        self.C = np.zeros(P_FAULTS)
        self._fbuf = np.zeros((n, P_FAULTS))  # f_hat of the last N steps (0 where not estimated)
        self._C_prev = np.full(P_FAULTS, np.nan)
        self.dC = np.full(P_FAULTS, np.nan)
        self.k = 0
        self.mode = MODE_INIT if config.variant == "ats" else (MODE_RTS if config.variant == "rts" else MODE_UKF)
        self.flags = np.zeros(P_FAULTS, dtype=bool)
        if config.variant == "rts":
            self.flags[:] = True
        self.f_hat = np.zeros(P_FAULTS)
        self.f_std = np.full(P_FAULTS, np.nan)
        self.gamma = np.zeros(L)
        self._all_cols = config.fault_columns == "all"
        self.T = np.asarray(config.threshold, float)
        self.eta = np.asarray(config.eta, float)
        self.elapsed = 0.0
        n_rw = 4096 if config.rewind_s > 0 else 1
        self._rw_t = np.full(n_rw, -np.inf)  # time of each stored correction
        self._rw_c = np.zeros((n_rw, L, P_FAULTS))  # K[:, i] (gamma_i - f_hat_i), i = V, alpha, beta
        self._rw_k = 0
        self.rewound = np.zeros(P_FAULTS)  # last rewind applied per sensor (state units of x_i)

    # --- step 1 ---------------------------------------------------------------------------
    def time_update(self, u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(30)-(34): returns (propagated sigma points (6,13), x_{k|k-1}, P_{k|k-1}) and stores
        sqrt(Q_d) for (35)."""
        u0 = u if self.u_prev is None else self.u_prev
        S = np.linalg.cholesky(self.P) * self.nu
        X = np.empty((L_STATES, 2 * L_STATES + 1))
        X[:, 0] = self.x
        X[:, 1 : L_STATES + 1] = self.x[:, None] - S  # (30b)
        X[:, L_STATES + 1 :] = self.x[:, None] + S  # (30c)
        Xp = propagate(X, u0, u, dt, self.tuning.integrator)  # (32)
        xp = Xp @ self.wm  # (33)
        D = Xp - xp[:, None]
        G = noise_matrix(xp)
        sq = G * (self.sigma_w * math.sqrt(dt))  # sqrt(Q_d): Q_d = G Q G^T dt
        Qd = sq @ sq.T
        if self._q_air:
            Qd[0:3, 0:3] += np.diag(self.q_air2 * dt)
            sq = np.linalg.cholesky(Qd)
        Pp = (D * self.wc) @ D.T + Qd  # (34)
        self._sqrtQ = sq
        return Xp, xp, Pp

    def output_prediction(
        self, Xp: np.ndarray, xp: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(35)-(39) on the 25 augmented points: (y_hat, P_xy, P_yy)."""
        L = L_STATES
        nsq = self.nu * self._sqrtQ
        Xa = np.empty((L, 4 * L + 1))
        Xa[:, : 2 * L + 1] = Xp
        Xa[:, 2 * L + 1 : 3 * L + 1] = Xp[:, :1] - nsq  # (35)
        Xa[:, 3 * L + 1 :] = Xp[:, :1] + nsq
        Dx = Xa - xp[:, None]
        if self.vane is None:  # y = x (19)-(24): Y* = X*, so P_yy = P_xy + R
            yh = Xa @ self.wm_a  # (37)
            Pxy = (Dx * self.wc_a) @ Dx.T  # (38)
            return yh, Pxy, Pxy + self.R  # (39)
        Ya = measure(Xa, u, self.vane)  # (36)
        yh = Ya @ self.wm_a  # (37)
        Dy = Ya - yh[:, None]
        Dyw = Dy * self.wc_a
        Pxy = Dx @ Dyw.T  # (38)
        Pyy = Dy @ Dyw.T + self.R  # (39)
        return yh, Pxy, Pyy

    # --- the full step ----------------------------------------------------------------------
    def step(self, u: np.ndarray, y: np.ndarray, dt: float, avail: np.ndarray | None = None,
             force: np.ndarray | None = None) -> StepResult:
        """One filter step with IMU input ``u`` (6,) at t_k, output ``y`` (6,), interval ``dt``.

        ``avail`` (6,) bool: outputs renewed since the last step (None: all). ``force`` (3,) bool:
        sensors flagged by another residual generator (``synthetic_angles``): F_A,i is set for
        them as if C_ii > T_i (the ATS variant after its initial update only)."""
        cfg = self.config
        Xp, xp, Pp = self.time_update(u, dt)
        if self.vane is None:
            # y = x: the 25 points give y_hat = x_{k|k-1}, P_xy = P_{k|k-1}, P_yy = P_{k|k-1} + R
            # exactly (test_augmented_points_reproduce_...), so take them directly
            yh, Pxy, Pyy = xp, Pp, Pp + self.R
        else:
            yh, Pxy, Pyy = self.output_prediction(Xp, xp, u)
        gamma = y - yh  # (40)
        gamma[5] = math.remainder(gamma[5], TWO_PI)  # yaw innovation wrapped to [-pi, pi]
        self.u_prev = u
        self.k += 1
        self.elapsed += dt
        if avail is None or avail.all():
            obs = None
            g = gamma
            S = Pyy
            Pxy_o = Pxy
            air = ALL3
        else:
            obs = np.flatnonzero(avail)
            g = gamma[obs]
            S = Pyy[np.ix_(obs, obs)]
            Pxy_o = Pxy[:, obs]
            air = avail[:P_FAULTS].copy()
        if obs is not None and obs.size == 0:  # nothing measured: prediction only
            self.x, self.P, self.gamma = xp, Pp, gamma
            nan3 = np.full(P_FAULTS, np.nan)
            return StepResult(self.mode, np.full(L_STATES, np.nan), self.C.copy(), self.flags.copy(),
                              np.zeros(P_FAULTS), np.zeros(P_FAULTS), nan3, 0)
        self._push_innovation(gamma, None if obs is None else air)
        # mode transitions and FDI
        prev_flags = self.flags
        if self.mode == MODE_INIT:
            full = min(self._cnt) > cfg.window
            if full and np.all(np.abs(self.dC) < self.eta):
                self.mode = MODE_UKF  # from the next step on
        elif cfg.variant == "ats":
            hit = self.C > self.T
            if force is not None:
                hit = hit | force
            if cfg.hold_z > 0:
                hit |= self.flags & (np.abs(self._fbuf.mean(axis=0)) > cfg.hold_z * self.f_std)
            self.flags = hit if obs is None else np.where(air, hit, self.flags)
            self.mode = MODE_RTS if self.flags.any() else MODE_UKF
        Si = np.linalg.inv(S)
        K = Pxy_o @ Si  # (44) / (47)
        f_hat = np.zeros(P_FAULTS)
        f_std = np.full(P_FAULTS, np.nan)
        x = xp + K @ g  # (48)
        P = Pp - K @ Pxy_o.T  # (49): K P_yy K^T = K P_xy^T
        if self.mode == MODE_RTS:
            sens = np.flatnonzero(air if self._all_cols else self.flags & air)
            if obs is None:
                rows = sens
            else:
                pos = {int(o): i for i, o in enumerate(obs)}
                rows = np.array([pos[int(s)] for s in sens], dtype=int)
            if rows.size:
                Sir = Si[rows]  # F^T P_yy^-1
                M = Sir[:, rows]  # F^T P_yy^-1 F
                Pf = 1.0 / M if M.size == 1 else np.linalg.inv(M)  # (43)
                fh = Pf @ (Sir @ g)  # (41)-(42)
                Kr = K[:, rows]  # K F
                x -= Kr @ fh  # (45): x^- + K (gamma - F f_hat)
                P += Kr @ Pf @ Kr.T  # (46): P^- - K (P_yy - F P^f F^T) K^T
                f_hat[sens] = fh
                f_std[sens] = np.sqrt(np.diag(Pf))
        if cfg.rewind_s > 0:
            self._rewind(x, K, g, f_hat, obs, prev_flags)
        self.P = 0.5 * (P + P.T)
        x[5] = math.remainder(x[5], TWO_PI)
        self.x = x
        self.f_hat, self.f_std, self.gamma = f_hat, f_std, gamma
        self._fbuf[self.k % cfg.window] = f_hat
        flags = self.flags if self.mode != MODE_INIT else np.zeros(P_FAULTS, dtype=bool)
        f_bar = np.where(flags, f_hat, 0.0)  # (67)
        if obs is not None:
            gamma = gamma.copy()
            gamma[~avail] = np.nan
        return StepResult(self.mode, gamma, self.C, flags, f_hat, f_bar, f_std,
                          6 if obs is None else int(obs.size))

    def _rewind(self, x: np.ndarray, K: np.ndarray, g: np.ndarray, f_hat: np.ndarray,
                obs: np.ndarray | None, prev_flags: np.ndarray) -> None:
        """Store this step's state corrections by the V, alpha, beta innovations,
        K[:, i] (gamma_i - f_hat_i), and at a new flag of sensor i subtract its corrections of
        the last ``rewind_s`` seconds from ``x`` (in place)."""
        j = self._rw_k % self._rw_t.size
        c = self._rw_c[j]
        if obs is None:
            c[:] = K[:, :P_FAULTS] * (g[:P_FAULTS] - f_hat)
        else:
            c[:] = 0.0
            for col, o in enumerate(obs.tolist()):
                if o < P_FAULTS:
                    c[:, o] = K[:, col] * (g[col] - f_hat[o])
        self._rw_t[j] = self.elapsed
        self._rw_k += 1
        if self.mode != MODE_RTS:
            return
        new = self.flags & ~prev_flags
        if new.any():
            recent = self._rw_t >= self.elapsed - self.config.rewind_s
            for i in np.flatnonzero(new).tolist():
                undo = self._rw_c[recent, :, i].sum(axis=0)
                x -= undo
                self.rewound[i] = undo[i]
                self._rw_c[recent, :, i] = 0.0  # never undo the same correction twice

    def _push_innovation(self, gamma: np.ndarray, air: np.ndarray | None) -> None:
        """Windowed innovation covariance (66), diagonal of the air-data block, and its change
        (64). ``air`` None: all three measured this step."""
        n = self.config.window
        g2 = gamma[:P_FAULTS] ** 2
        cnt = self._cnt
        if air is None and cnt[0] == cnt[1] == cnt[2]:
            self._buf[cnt[0] % n] = g2
            k = cnt[0] + 1
            self._cnt = [k, k, k]
            C = self._buf.sum(axis=0) / min(k, n)
        else:
            for i in range(P_FAULTS):
                if air is None or air[i]:
                    self._buf[cnt[i] % n, i] = g2[i]
                    cnt[i] += 1
            C = self._buf.sum(axis=0) / np.array([max(min(c, n), 1) for c in cnt])
        self.dC = C - self._C_prev  # (64)
        self._C_prev = C
        self.C = C
