"""Thresholds for GLRT statistics from Weibull fits, Hansen & Blanke (43)-(44) and Fig. 10.

Under H0 the GLRT statistic x is fitted by a Weibull distribution (43)

    P(x; b_w, k_w) = 1 - exp(-(x / b_w)^k_w),   b_w scale, k_w shape,

and the threshold for a false-alarm probability P_FA per decision is (44)

    gamma = b_w (-ln P_FA)^(1/k_w).

Fig. 10: k_w is nearly the same from flight to flight while b_w follows the
weather. So each calibration flight gets its own fit; the pooled shape is the
fit of all flights' statistics each divided by its own b_w (the "per-flight scale
normalisation"), and the design scale is either the largest flight's b_w (a fixed
threshold safe in the roughest calibration weather) or, for the weather-following
threshold, a power law b_w(s) = b_ref (s / s_ref)^kappa in an online disturbance
index s fitted across the flights.

Per-hour rates: the statistic is computed on a sliding window of T_w seconds, so
consecutive values are strongly dependent; an hour is counted as 3600 / T_w
independent decisions, P_FA = pfa_per_hour * T_w / 3600.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

EULER_GAMMA = 0.5772156649015329


def threshold(b_w: float, k_w: float, p_fa: float) -> float:
    """gamma of (44)."""
    return b_w * (-math.log(p_fa)) ** (1.0 / k_w)


def exceedance(x: float, b_w: float, k_w: float) -> float:
    """Right tail Q(x; b_w, k_w) = 1 - P(x; b_w, k_w) of (43)."""
    return math.exp(-((max(x, 0.0) / b_w) ** k_w))


def p_fa_per_decision(pfa_per_hour: float, window_s: float) -> float:
    """Per-decision P_FA for a per-hour rate, counting 3600 / T_w independent decisions an hour."""
    return min(pfa_per_hour * window_s / 3600.0, 0.5)


@dataclass
class WeibullFit:
    k: float  # shape k_w
    b: float  # scale b_w
    n: int  # samples fitted
    n_eff: float  # effective independent samples (for the confidence bounds)
    k_ci: tuple[float, float]
    b_ci: tuple[float, float]


def fit_weibull(x: np.ndarray, n_eff: float | None = None, conf: float = 0.99) -> WeibullFit:
    """MLE of (43) with ``scipy.stats.weibull_min.fit`` (location fixed at 0).

    Confidence bounds are asymptotic, from the Weibull Fisher information per sample
    (shape k, scale b):  I_kk = (pi^2/6 + (1 - g)^2)/k^2,  I_bb = k^2/b^2,
    I_kb = -(1 - g)/b  (g Euler's constant), scaled by ``n_eff`` independent samples
    (the sliding-window statistic is autocorrelated, so n_eff < n).
    """
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    x = np.maximum(x, 1e-6)
    k, _, b = stats.weibull_min.fit(x, floc=0.0)
    n = x.size
    ne = float(n if n_eff is None else max(min(n_eff, n), 2.0))
    one_g = 1.0 - EULER_GAMMA
    info = np.array([[(math.pi**2 / 6 + one_g**2) / k**2, -one_g / b], [-one_g / b, k**2 / b**2]]) * ne
    cov = np.linalg.inv(info)
    z = stats.norm.ppf(0.5 + conf / 2)
    sk, sb = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
    return WeibullFit(float(k), float(b), n, ne, (k - z * sk, k + z * sk), (b - z * sb, b + z * sb))


#: width (in natural log) of the bins of a ``LogSums`` and the order of its moments: with |log x -
#: c_b| <= LOG_BIN / 2 in bin b, sum x^k = sum_b e^(k c_b) sum_j k^j / j! M_bj is exact to
#: (k LOG_BIN / 2)^(ORDER + 1) / (ORDER + 1)! relative, 2e-18 at k = 5, 4e-11 at k = 12
LOG_BIN = 0.5
ORDER = 20


@dataclass
class LogSums:
    """A fixed-size summary of positive samples from which every sum a Weibull likelihood takes
    (count, sum log x, sum x^k and sum x^k log x for any k) follows: per bin b of log x (width
    ``LOG_BIN``, centre c_b) the moments M_bj = sum (log x - c_b)^j, j = 0..ORDER. Its size is set
    by the samples' range, log(max / min) / LOG_BIN bins, not their number; two merge by adding."""

    bins: np.ndarray  # bin indices b (c_b = (b + 1/2) LOG_BIN), sorted
    m: np.ndarray  # (bins, ORDER + 1) moments

    @staticmethod
    def of(x: np.ndarray) -> LogSums:
        lx = np.log(np.asarray(x, dtype=float))
        b = np.floor(lx / LOG_BIN).astype(np.int64)
        bins, inv = np.unique(b, return_inverse=True)
        d = lx - (bins[inv] + 0.5) * LOG_BIN
        m = np.empty((bins.size, ORDER + 1))
        p = np.ones_like(d)
        for j in range(ORDER + 1):
            m[:, j] = np.bincount(inv, weights=p, minlength=bins.size)
            p = p * d
        return LogSums(bins, m)

    def merge(self, other: LogSums) -> LogSums:
        bins = np.union1d(self.bins, other.bins)
        m = np.zeros((bins.size, ORDER + 1))
        m[np.searchsorted(bins, self.bins)] += self.m
        m[np.searchsorted(bins, other.bins)] += other.m
        return LogSums(bins, m)

    @property
    def n(self) -> int:
        return int(round(float(self.m[:, 0].sum())))

    def log_sum(self) -> float:
        """sum log x."""
        return float(((self.bins + 0.5) * LOG_BIN) @ self.m[:, 0] + self.m[:, 1].sum())

    def power_sums(self, k: float, shift: float = 0.0) -> tuple[float, float]:
        """(sum (x / e^shift)^k, sum (x / e^shift)^k log x)."""
        c = (self.bins + 0.5) * LOG_BIN
        coef = np.cumprod(np.concatenate([[1.0], k / np.arange(1.0, ORDER + 1)]))  # k^j / j!
        poly = self.m @ coef
        poly_log = c * poly + self.m[:, 1:] @ coef[:-1]
        w = np.exp(k * (c - shift))
        return float(w @ poly), float(w @ poly_log)


def weibull_mle(x: LogSums) -> tuple[float, float]:
    """(k, b): maximum likelihood of (43) on the samples of ``x``, from the profile equation
    sum x^k log x / sum x^k - 1/k = mean log x (b = (mean x^k)^(1/k))."""
    from scipy.optimize import brentq

    n = x.n
    mean_log = x.log_sum() / n
    shift = float((x.bins[-1] + 0.5) * LOG_BIN)

    def g(k: float) -> float:
        s0, s1 = x.power_sums(k, shift)
        return s1 / s0 - 1.0 / k - mean_log

    lo, hi = 1e-3, 1e3
    k = lo if g(lo) >= 0 else hi if g(hi) <= 0 else brentq(g, lo, hi, xtol=1e-14, rtol=1e-13)
    return k, math.exp(shift) * (x.power_sums(k, shift)[0] / n) ** (1.0 / k)


def fit_weibull_tail(x: np.ndarray, tail: float = 0.05, n_eff: float | None = None,
                     conf: float = 0.99) -> WeibullFit:
    """Weibull (43) fitted to the upper ``tail`` fraction of the sample only: ``fit_weibull_tail_sums``
    of the sample (values below 1e-9 taken as 1e-9) and of its part above the (1 - tail) quantile u."""
    x = np.asarray(x, dtype=float)
    x = np.maximum(x[np.isfinite(x)], 1e-9)
    u = float(np.quantile(x, 1.0 - tail))
    return fit_weibull_tail_sums(LogSums.of(x), LogSums.of(x[x > u]), u, n_eff, conf)


def fit_weibull_tail_sums(whole: LogSums, hi: LogSums, u: float, n_eff: float | None = None,
                          conf: float = 0.99) -> WeibullFit:
    """Weibull (43) fitted to the samples above u only (``hi``; ``whole`` all of them).

    The samples below the (1 - tail) quantile u enter as left-censored at u, so the
    MLE maximises  sum_{x_i > u} log f(x_i; b, k) + n_below log P(u; b, k).  The paper
    notes that its GLRT output departs from the Weibull in the high end (Fig. 9); a
    threshold for P_FA ~ 1e-5 is an extrapolation of the tail, so the tail is what is
    fitted. Starts from the maximum likelihood fit of the whole sample (``weibull_mle``);
    the confidence bounds come from the numerical Hessian of the censored likelihood
    scaled to ``n_eff`` independent samples. The sums come from ``LogSums``, so samples
    pooled over many flights fit in bounded memory.
    """
    from scipy import optimize

    n, n_hi = whole.n, hi.n
    n_lo = n - n_hi
    k0, b0 = weibull_mle(whole)
    slog = hi.log_sum()

    def nll(theta: np.ndarray) -> float:
        lk, lb = theta
        k, b = math.exp(lk), math.exp(lb)
        z = hi.power_sums(k, lb)[0]
        ll_hi = n_hi * (lk - lb) + (k - 1.0) * (slog - n_hi * lb) - z
        pu = -math.expm1(-((u / b) ** k))
        return -(ll_hi + n_lo * math.log(max(pu, 1e-300)))

    r = optimize.minimize(nll, [math.log(k0), math.log(b0)], method="Nelder-Mead",
                          options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 4000})
    lk, lb = r.x
    k, b = math.exp(lk), math.exp(lb)
    # numerical Hessian in (log k, log b) for the bounds
    h = 1e-4
    H = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            e_i, e_j = np.eye(2)[i] * h, np.eye(2)[j] * h
            H[i, j] = (nll(r.x + e_i + e_j) - nll(r.x + e_i - e_j) - nll(r.x - e_i + e_j)
                       + nll(r.x - e_i - e_j)) / (4 * h * h)
    ne = float(n if n_eff is None else max(min(n_eff, n), 2.0))
    try:
        cov = np.linalg.inv(H) * (n / ne)
        sk, sb = math.sqrt(max(cov[0, 0], 0.0)), math.sqrt(max(cov[1, 1], 0.0))
    except np.linalg.LinAlgError:
        sk = sb = math.inf
    z = stats.norm.ppf(0.5 + conf / 2)
    return WeibullFit(k, b, n, ne, (k * math.exp(-z * sk), k * math.exp(z * sk)),
                      (b * math.exp(-z * sb), b * math.exp(z * sb)))


def pooled_shape(flights: list[np.ndarray], scales: list[float], tail: float | None = None,
                 n_eff: float | None = None) -> WeibullFit:
    """Shape k_w of all flights pooled after dividing each by its own scale b_w (Fig. 10);
    with ``tail`` the pooled fit is ``fit_weibull_tail``."""
    pooled = np.concatenate([np.asarray(f, dtype=float) / b for f, b in zip(flights, scales, strict=True)])
    return fit_weibull(pooled, n_eff) if tail is None else fit_weibull_tail(pooled, tail, n_eff)


def fit_weather_law(scales: list[float], index: list[float]) -> tuple[float, float, float]:
    """Least-squares power law log b_w = log b_ref + kappa log(s / s_ref) across flights.

    Returns (b_ref, s_ref, kappa) with s_ref the median index; kappa is clipped at 0
    (a rougher sky never lowers the threshold) and is 0 with fewer than 3 flights.
    """
    b = np.log(np.asarray(scales, dtype=float))
    s = np.asarray(index, dtype=float)
    s_ref = float(np.median(s))
    if len(b) < 3 or np.ptp(np.log(s)) < 1e-6:
        return float(np.exp(b.max())), s_ref, 0.0
    ls = np.log(s / s_ref)
    kappa, intercept = np.polyfit(ls, b, 1)
    kappa = max(float(kappa), 0.0)
    # the reference scale covers every calibration flight at its own index (upper envelope)
    b_ref = float(np.exp(np.max(b - kappa * ls)))
    return b_ref, s_ref, kappa


def weather_factor(s: float | np.ndarray, s_ref: float, kappa: float, ratio_lo: float,
                   ratio_hi: float) -> float | np.ndarray:
    """The weather law's scaling of a threshold, clip(s / s_ref, lo, hi)^kappa; 1 where the
    turbulence index s is not positive (not known yet). Floats or arrays of s."""
    if isinstance(s, float):
        return min(max(s / s_ref, ratio_lo), ratio_hi) ** kappa if kappa != 0.0 and s > 0.0 else 1.0
    s = np.asarray(s, dtype=float)
    return np.where(s > 0.0, np.clip(np.where(s > 0.0, s, s_ref) / s_ref, ratio_lo, ratio_hi) ** kappa, 1.0)


class WeatherFollowingThreshold:
    """gamma(t) = b_ref * clip(s(t)/s_ref, lo, hi)^kappa * (-ln P_FA)^(1/k_w).

    ``s`` is an online disturbance index a pitot fault does not inflate (the
    pipeline uses the RMS of the vertical specific force about its running mean).
    With kappa = 0 it is the fixed threshold (44).
    """

    def __init__(self, b_ref: float, k_w: float, p_fa: float, s_ref: float, kappa: float,
                 ratio_lo: float = 0.5, ratio_hi: float = 4.0) -> None:
        self.base = threshold(b_ref, k_w, p_fa)
        self.s_ref = s_ref
        self.kappa = kappa
        self.lo, self.hi = ratio_lo, ratio_hi

    def __call__(self, s: float) -> float:
        if self.kappa == 0.0 or not s > 0.0:
            return self.base
        return self.base * weather_factor(s, self.s_ref, self.kappa, self.lo, self.hi)


class RunningRMS:
    """RMS of a signal about its own exponentially weighted mean: the mean follows with
    time constant ``mean_tau`` [s] (a high-pass), the mean square is averaged over ``tau``.

    The disturbance index for the weather-following threshold: vertical specific
    force fluctuates with turbulence whatever the pitot reads.
    """

    def __init__(self, tau: float, mean_tau: float | None = None) -> None:
        self.tau = tau
        self.mean_tau = tau if mean_tau is None else mean_tau
        self.mean = math.nan
        self.var = 0.0

    def update(self, x: float, dt: float) -> float:
        if not math.isfinite(self.mean):
            self.mean = x
            return 0.0
        dt = max(dt, 0.0)
        d = x - self.mean
        self.mean += min(dt / self.mean_tau, 1.0) * d
        self.var += min(dt / self.tau, 1.0) * (d * d - self.var)
        return math.sqrt(self.var)

    @property
    def value(self) -> float:
        return math.sqrt(self.var)
