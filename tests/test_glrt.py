"""Cauchy GLRT (Hansen & Blanke (39)-(42)): MLE accuracy, sliding warm start, pre-whitening."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize, stats

from groundfdi.methods.glrt import PreWhitener, SlidingCauchyGLRT, cauchy_loglik, cauchy_mle, fit_ar, whiten


def _tight_glr(x: np.ndarray) -> float:
    """Reference: both hypotheses maximised by Nelder-Mead from several starts."""

    def nll1(p: np.ndarray) -> float:
        return -float(cauchy_loglik(x, p[0], np.exp(p[1])))

    def nll0(p: np.ndarray) -> float:
        return -float(cauchy_loglik(x, 0.0, np.exp(p[0])))

    s = np.log(stats.iqr(x) / 2 + 1e-9)
    best1 = min(
        optimize.minimize(nll1, [x0, s], method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12}).fun
        for x0 in (0.0, np.median(x), np.mean(x))
    )
    best0 = optimize.minimize_scalar(lambda t: nll0(np.array([t])), bounds=(s - 8, s + 8), method="bounded",
                                     options={"xatol": 1e-10}).fun
    return best0 - best1


@pytest.mark.parametrize("seed", range(4))
def test_cauchy_mle_reaches_the_optimum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = stats.cauchy.rvs(loc=0.7, scale=0.4, size=50, random_state=rng)
    x0, beta = cauchy_mle(x)
    ref = optimize.minimize(lambda p: -float(cauchy_loglik(x, p[0], np.exp(p[1]))), [np.median(x), 0.0],
                            method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12})
    assert float(cauchy_loglik(x, x0, beta)) >= -ref.fun - 1e-8
    polish = optimize.minimize(lambda p: -float(cauchy_loglik(x, p[0], np.exp(p[1]))), [x0, np.log(beta)],
                               method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-14})
    assert float(cauchy_loglik(x, x0, beta)) >= -polish.fun - 1e-8  # a stationary point ...
    assert float(cauchy_loglik(x, x0, beta)) >= -ref.fun - 1e-8  # ... at least as good as the reference


def test_sliding_statistic_matches_a_tight_batch_optimum() -> None:
    rng = np.random.default_rng(7)
    n = 50
    x = stats.cauchy.rvs(scale=0.3, size=600, random_state=rng)
    x[300:] += 1.0  # a step: the window's optimum moves, the warm start must follow
    glrt = SlidingCauchyGLRT(1, n, iterations=1)
    errs = []
    for k, xk in enumerate(x):
        g = glrt.step(np.array([xk]))[0]
        if k >= n - 1 and k % 7 == 0:
            errs.append(abs(g - _tight_glr(x[k - n + 1 : k + 1])))
    errs = np.asarray(errs)
    assert np.median(errs) < 2e-3
    assert np.quantile(errs, 0.95) < 0.05
    assert errs.max() < 0.2


def test_statistic_separates_h0_from_an_offset_and_is_scale_invariant() -> None:
    rng = np.random.default_rng(11)
    w = stats.cauchy.rvs(scale=1.0, size=(2, 400), random_state=rng)
    glrt_a = SlidingCauchyGLRT(2, 50)
    glrt_b = SlidingCauchyGLRT(2, 50)
    out_a, out_b = [], []
    for k in range(400):
        col = w[:, k] + np.array([0.0, 1.5])
        out_a.append(glrt_a.step(col).copy())
        out_b.append(glrt_b.step(10.0 * col).copy())
    a, b = np.asarray(out_a)[50:], np.asarray(out_b)[50:]
    assert np.median(a[:, 0]) < 1.5  # H0: about chi2(1)/2
    assert np.median(a[:, 1]) > 8.0  # offset of 1.5 scale units
    np.testing.assert_allclose(a, b, atol=1e-6)  # invariant to the residual's scale


def test_ar_fit_and_whitening() -> None:
    rng = np.random.default_rng(5)
    e = rng.standard_normal(20000)
    r = np.zeros_like(e)
    for k in range(1, e.size):
        r[k] = 0.8 * r[k - 1] + e[k]
    phi = fit_ar(r, 2)
    assert phi[0] == pytest.approx(0.8, abs=0.03)
    assert abs(phi[1]) < 0.03
    ew = whiten(r, phi)
    rho1 = np.corrcoef(ew[1:], ew[:-1])[0, 1]
    assert abs(rho1) < 0.03
    pw = PreWhitener(phi[None, :])
    stream = np.array([pw(np.array([v]))[0] for v in r[:200]])
    np.testing.assert_allclose(stream[2:], ew[2:200], atol=1e-12)


def test_a_window_of_equal_samples_does_not_blind_the_glrt() -> None:
    """A residual held at exactly zero for a while (nothing to compare yet) fills the window with
    equal samples: the scale fit must stop at its floor, not underflow into NaN estimates that the
    warm start would carry on for the rest of the flight. A bias afterwards is still seen."""
    rng = np.random.default_rng(3)
    g = SlidingCauchyGLRT(1, 20)
    stats = [g.step(np.array([x]))[0] for x in rng.standard_cauchy(40)]
    stats += [g.step(np.zeros(1))[0] for _ in range(200)]
    stats += [g.step(np.array([x]))[0] for x in rng.standard_cauchy(40)]
    biased = [g.step(np.array([x + 5.0]))[0] for x in rng.standard_cauchy(40)]
    assert np.all(np.isfinite(stats + biased)) and np.all(np.isfinite(g.location))
    assert max(biased) > 5.0
