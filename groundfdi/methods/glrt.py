"""Cauchy GLRT change detector of Hansen & Blanke, Section VIII, eqs. (39)-(42).

Hypotheses on a window of N pre-whitened residual samples x[n] (39):

    H0: x[n] = w[n]          H1: x[n] = A + w[n]

with w Cauchy distributed (40),  p(x; x0, beta) = beta / (pi ((x - x0)^2 + beta^2)),
x0 the location and beta the half-width at half-maximum. The GLRT (41)/(42) compares
the maximised likelihoods, H1 with (x0_hat, beta_hat_1) free, H0 with x0 = 0 and its
own maximum-likelihood scale beta_hat_0 (DESIGN.md erratum: the paper's denominator
re-uses the H1 scale). This module returns the *log* ratio

    g = sum_i log p(x_i; x0_hat, beta_hat_1) - sum_i log p(x_i; 0, beta_hat_0)  >= 0,

which is what the Weibull thresholds (43)/(44) are fitted to; g is invariant to the
scale of the residual because both hypotheses estimate beta.

Cost: the window slides by one sample per call, so the MLE of the previous window is
an excellent start for the next (Section VIII-D). A couple of safeguarded Newton steps
per sample (Fisher scoring where the Cauchy likelihood is not locally concave) keep
the estimates at the optimum; H0's log-likelihood is concave in tau = log beta, so
its one-dimensional Newton is always safe. All residuals of a pipeline are stacked in
one (M, N) array so the numpy overhead is paid once for all M tests.

Pre-whitening: the residual is passed through the AR(p) error filter
e_k = r_k - sum_j phi_j r_{k-j} fitted (Yule-Walker) on fault-free data, so the
window's samples are close to independent as the likelihood (42) assumes (Fig. 8).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_toeplitz

#: the smallest Cauchy scale beta a window is given: a window of (nearly) equal samples (a residual
#: held at zero) otherwise drives log beta down until beta^2 underflows, and 1/(d^2 + beta^2) turns
#: the estimates into NaN for the rest of the flight (the warm start carries them on)
SCALE_FLOOR = 1e-9
LOG_SCALE_FLOOR = math.log(SCALE_FLOOR)

def fit_ar(x: np.ndarray, order: int) -> np.ndarray:
    """Yule-Walker AR(``order``) coefficients phi of a (fault-free) residual series.

    A robust autocovariance is used (values clipped at 5 median absolute deviations),
    because the residuals are heavy-tailed (Cauchy-like).
    """
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if order == 0 or x.size <= 4 * order:
        return np.zeros(order)
    med = np.median(x)
    mad = np.median(np.abs(x - med)) or 1.0
    x = np.clip(x - med, -5 * mad, 5 * mad)
    n = x.size
    return ar_from_autocovariance(np.array([x[: n - k] @ x[k:] / n for k in range(order + 1)]), order)


def ar_from_autocovariance(acov: np.ndarray, order: int) -> np.ndarray:
    """The Yule-Walker solution phi for autocovariances ``acov`` at lags 0..order (zeros when
    the series has no variance)."""
    if acov[0] <= 0:
        return np.zeros(order)
    return solve_toeplitz(acov[:order], acov[1 : order + 1])


def whiten(x: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Apply the AR error filter to a whole series (first p samples use zero history)."""
    from scipy.signal import lfilter

    return lfilter(np.concatenate([[1.0], -np.asarray(phi, dtype=float)]), [1.0], np.asarray(x, dtype=float))


class PreWhitener:
    """Streaming AR error filter for M residuals at once: e_k = r_k - sum_j phi_j r_{k-j}."""

    def __init__(self, phi: np.ndarray) -> None:
        self.phi = np.atleast_2d(np.asarray(phi, dtype=float))  # (M, p)
        self.hist = np.zeros_like(self.phi)  # r_{k-1} ... r_{k-p}
        self.count = 0

    def reset(self) -> None:
        self.hist[:] = 0.0
        self.count = 0

    def __call__(self, r: np.ndarray) -> np.ndarray:
        p = self.phi.shape[1]
        if p == 0:
            return r
        e = r - (self.phi * self.hist).sum(axis=1) if self.count >= p else r.copy()
        self.hist[:, 1:] = self.hist[:, :-1]
        self.hist[:, 0] = r
        self.count += 1
        return e


def cauchy_loglik(x: np.ndarray, x0: np.ndarray | float, beta: np.ndarray | float) -> np.ndarray:
    """sum_i log p(x_i; x0, beta) of (40) along the last axis."""
    x = np.asarray(x, dtype=float)
    x0 = np.asarray(x0, dtype=float)[..., None]
    beta = np.asarray(beta, dtype=float)[..., None]
    return np.sum(np.log(beta / math.pi) - np.log((x - x0) ** 2 + beta**2), axis=-1)


def _h1_newton(w: np.ndarray, x0: np.ndarray, tau: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """One safeguarded Newton step of the H1 log-likelihood in (x0, tau = log beta), rows independent.

    l = N tau - sum log(d^2 + b2),  d = x - x0, b2 = beta^2, s = d^2 + b2:
      dl/dx0 = sum 2d/s,            dl/dtau = N - sum 2 b2/s
      d2l/dx0^2 = sum 2(d^2 - b2)/s^2,  d2l/dx0 dtau = -sum 4 d b2/s^2,  d2l/dtau^2 = -sum 4 b2 d^2/s^2
    Where the Hessian is not negative definite, Fisher scoring (I = diag(N/(2 b2), N/2)) is used.
    """
    b2 = np.exp(2.0 * tau)[:, None]
    d = w - x0[:, None]
    d2 = d * d
    inv = 1.0 / (d2 + b2)
    inv2 = inv * inv
    g_x = 2.0 * np.sum(d * inv, axis=1)
    g_t = n - 2.0 * b2[:, 0] * np.sum(inv, axis=1)
    h_xx = 2.0 * np.sum((d2 - b2) * inv2, axis=1)
    h_xt = -4.0 * b2[:, 0] * np.sum(d * inv2, axis=1)
    h_tt = -4.0 * b2[:, 0] * np.sum(d2 * inv2, axis=1)
    det = h_xx * h_tt - h_xt * h_xt
    ok = (h_xx < 0.0) & (det > 1e-12 * (h_xx * h_xx + h_tt * h_tt))
    safe_det = np.where(ok, det, 1.0)
    dx_newton = -(h_tt * g_x - h_xt * g_t) / safe_det
    dt_newton = -(-h_xt * g_x + h_xx * g_t) / safe_det
    beta = np.sqrt(b2[:, 0])
    dx = np.where(ok, dx_newton, g_x * 2.0 * b2[:, 0] / n)
    dt = np.where(ok, dt_newton, g_t * 2.0 / n)
    dx = np.clip(dx, -2.0 * beta, 2.0 * beta)
    dt = np.clip(dt, -1.0, 1.0)
    return x0 + dx, tau + dt


def _h0_newton(w2: np.ndarray, tau: np.ndarray, n: int) -> np.ndarray:
    """One Newton step of the H0 (x0 = 0) log-likelihood in tau; it is concave in tau."""
    b2 = np.exp(2.0 * tau)[:, None]
    inv = 1.0 / (w2 + b2)
    g = n - 2.0 * b2[:, 0] * np.sum(inv, axis=1)
    h = -4.0 * b2[:, 0] * np.sum(w2 * inv * inv, axis=1)
    return tau + np.clip(-g / np.minimum(h, -1e-12), -1.0, 1.0)


def cauchy_mle(x: np.ndarray, x0: float | None = None, iterations: int = 60,
               fix_location: bool = False) -> tuple[float, float]:
    """Cauchy MLE (x0_hat, beta_hat) of one sample, from a robust start (median, half IQR)."""
    x = np.asarray(x, dtype=float)[None, :]
    n = x.shape[1]
    q1, med, q3 = np.percentile(x, [25, 50, 75])
    loc = np.array([0.0 if fix_location else (med if x0 is None else x0)])
    tau = np.array([math.log(max((q3 - q1) / 2.0, SCALE_FLOOR))])
    for _ in range(iterations):
        if fix_location:
            tau = _h0_newton((x - loc[0]) ** 2, tau, n)
        else:
            loc, tau = _h1_newton(x, loc, tau, n)
    return float(loc[0]), float(math.exp(tau[0]))


class SlidingCauchyGLRT:
    """GLRT (42) over a sliding window of N samples, for M residuals stacked.

    ``step(x)`` takes the M new (already whitened) samples and returns the M log
    likelihood ratios g (0 until the window is full). ``location`` and ``scale``
    are the H1 estimates (x0_hat, beta_hat_1), ``scale0`` the H0 scale.

    Per sample, ``iterations`` Fisher-scoring steps are taken from the previous
    window's estimates, H1 and H0 rows stacked in one (2M, N) array: with the
    Cauchy information I = diag(N/(2 beta^2), N/2) in (x0, tau = log beta),

        x0  += (2 beta^2/N) sum 2 d/s,   tau += (2/N) (N - sum 2 beta^2/s),
        d = x - x0, s = d^2 + beta^2

    (x0 held at 0 on the H0 rows). The first full window is solved from a robust
    start (median, half inter-quartile range) to convergence with safeguarded Newton.
    """

    def __init__(self, m: int, window: int, iterations: int = 1) -> None:
        self.m = m
        self.n = window
        self.iterations = iterations
        self.buf = np.zeros((2 * m, window))  # rows 0..m-1: H1, rows m..2m-1: H0 (same data)
        self.reset()

    def reset(self) -> None:
        self.buf[:] = 0.0
        self.count = 0
        self.pos = 0
        self.loc = np.zeros(2 * self.m)  # H1 locations, then zeros for H0
        self.tau = np.zeros(2 * self.m)  # H1 log scales, then H0 log scales
        self.free = np.concatenate([np.ones(self.m), np.zeros(self.m)])
        self.stat = np.zeros(self.m)

    @property
    def ready(self) -> bool:
        return self.count >= self.n

    @property
    def location(self) -> np.ndarray:
        return self.loc[: self.m]

    @property
    def scale(self) -> np.ndarray:
        return np.exp(self.tau[: self.m])

    @property
    def scale0(self) -> np.ndarray:
        return np.exp(self.tau[self.m :])

    def _initial_fit(self) -> None:
        m, n = self.m, self.n
        data = self.buf[:m]
        q1, med, q3 = np.percentile(data, [25, 50, 75], axis=1)
        x0 = med
        tau1 = tau0 = np.log(np.maximum((q3 - q1) / 2.0, SCALE_FLOOR))
        w2 = data * data
        for _ in range(40):
            x0, tau1 = _h1_newton(data, x0, tau1, n)
            tau0 = _h0_newton(w2, tau0, n)
        self.loc = np.concatenate([x0, np.zeros(m)])
        self.tau = np.concatenate([tau1, tau0])

    def step(self, x: np.ndarray) -> np.ndarray:
        m, n = self.m, self.n
        buf = self.buf
        buf[:m, self.pos] = x
        buf[m:, self.pos] = x
        self.pos = (self.pos + 1) % n
        self.count += 1
        if self.count < n:
            return self.stat
        if self.count == n:
            self._initial_fit()
        loc, tau, free = self.loc, self.tau, self.free
        for _ in range(self.iterations):
            beta = np.exp(tau)
            b2 = beta * beta
            d = buf - loc[:, None]
            inv = 1.0 / (d * d + b2[:, None])
            loc = loc + free * np.clip((4.0 / n) * b2 * (d * inv).sum(axis=1), -2.0 * beta, 2.0 * beta)
            tau = np.maximum(tau + np.clip(2.0 - (4.0 / n) * b2 * inv.sum(axis=1), -1.0, 1.0), LOG_SCALE_FLOOR)
        d = buf - loc[:, None]
        ll = n * tau - np.log(d * d + np.exp(2.0 * tau)[:, None]).sum(axis=1)  # l + N log(pi)
        stat = ll[:m] - ll[m:]
        # H1 contains H0: a local optimum below H0 means the warm start lost the mode; restart there
        lost = stat < 0.0
        if lost.any():
            loc[:m] = np.where(lost, 0.0, loc[:m])
            tau[:m] = np.where(lost, tau[m:], tau[:m])
            stat = np.where(lost, 0.0, stat)
        self.loc, self.tau = loc, tau
        self.stat = stat
        return stat
