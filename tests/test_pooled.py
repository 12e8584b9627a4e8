"""calibrate/pooled.py: pooled statistics over kept per-log data equal numpy's on the concatenated
samples, from summaries whose size does not grow with a log's length."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from groundfdi.calibrate import pooled
from groundfdi.calibrate.airdata import (
    fit_thresholds,
    fit_turbulence_thresholds,
    pooled_thresholds,
    pooled_turbulence_thresholds,
)
from groundfdi.calibrate.pooled import InProcess, Moments, pooled_median, pooled_quantiles


def _values(x: np.ndarray) -> np.ndarray:
    return x


def _numbers(x) -> int:
    """How many numbers a summary holds."""
    if isinstance(x, np.ndarray):
        return x.size
    if isinstance(x, (list, tuple)):
        return sum(_numbers(v) for v in x)
    if isinstance(x, dict):
        return sum(_numbers(v) for v in x.values())
    if dataclasses.is_dataclass(x):
        return sum(_numbers(getattr(x, f.name)) for f in dataclasses.fields(x))
    return 0 if x is None else 1


class Recording(InProcess):
    """The in-process corpus, noting how many numbers every summary brought back holds, per log."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, list[int]]] = []

    def each(self, fn, kept, *extra, per_log=None):
        sizes: list[int] = []
        self.calls.append((fn.__name__, sizes))
        for out in super().each(fn, kept, *extra, per_log=per_log):
            sizes.append(_numbers(out))
            yield out


def _logs(rng: np.random.Generator, sizes: list[int]) -> list[np.ndarray]:
    logs = [rng.standard_cauchy(n) for n in sizes]
    logs[1][: sizes[1] // 3] = 0.25  # a run of ties
    return logs


@pytest.mark.parametrize("gather", [8, 4096])
def test_pooled_quantiles_and_median_are_numpy_on_the_concatenation(monkeypatch, gather):
    monkeypatch.setattr(pooled, "GATHER", gather)  # 8: many rounds of narrowing before the gather
    rng = np.random.default_rng(7)
    for sizes in ([1], [5, 3000, 1, 800], [2, 2]):
        logs = _logs(rng, sizes) if len(sizes) > 1 and sizes[1] > 2 else [rng.normal(size=n) for n in sizes]
        x = np.concatenate(logs)
        qs = [0.0, 0.1, 0.5, 0.9, 0.999, 1.0]
        got = pooled_quantiles(InProcess(), logs, _values, (), qs)
        assert got == [float(np.quantile(x, q)) for q in qs]  # bit for bit
        assert pooled_median(InProcess(), logs, _values, ()) == float(np.median(x))
        if x.size > 1:  # the other parity
            assert pooled_median(InProcess(), logs[:-1] + [logs[-1][:-1]], _values, ()) == float(np.median(x[:-1]))


def test_merged_moments_are_those_of_the_concatenation():
    rng = np.random.default_rng(3)
    parts = [rng.gamma(2.0, 3.0, n) + 100.0 for n in (1, 10, 5000, 77)]
    m = pooled.merge_all(Moments.of(p) for p in parts)
    x = np.concatenate(parts)
    assert m is not None and m.n == x.size and m.max == x.max()
    assert m.mean == pytest.approx(np.mean(x), rel=1e-14) and m.var == pytest.approx(np.var(x), rel=1e-11)


def _stats(rng: np.random.Generator, n: int) -> tuple:
    C = rng.gamma(4.0, 0.25, (n, 3)) * (1 + np.arange(3))
    I2 = rng.gamma(2.0, 1.0, n)
    C[:, 0] += 0.3 * I2  # rougher air, larger C_V
    dC = rng.normal(0, 0.1, (n, 3))
    dC[::50, 2] = np.nan
    return C, dC, I2, n * 0.02, 0.02


def test_airdata_pooled_fits_are_the_fits_of_the_stacked_samples_from_fixed_size_summaries(monkeypatch):
    monkeypatch.setattr(pooled, "GATHER", 64)
    rng = np.random.default_rng(11)
    short, long = _stats(rng, 400), _stats(rng, 40_000)
    kept = [short, long]
    C, dC, I2 = (np.concatenate([short[j], long[j]]) for j in range(3))
    hours = (short[3] + long[3]) / 3600
    corpus = Recording()
    # against the fits of one log holding every sample (numpy's moments and quantiles on the array)
    T, eta = pooled_thresholds(corpus, kept, None, 0.01, 10, 0.02)
    T1, eta1 = fit_thresholds(C, dC, hours, 0.01, 10, 0.02)
    assert eta == eta1 and T == pytest.approx(T1, rel=1e-10)  # moments merged: equal but for rounding
    *Tk, k = pooled_turbulence_thresholds(corpus, kept, 0.01, 10, 0.02)
    *Tk1, k1 = fit_turbulence_thresholds(C, dC, I2, hours, 0.01, 10, 0.02)
    assert Tk[1] == Tk1[1] and Tk[0] == pytest.approx(Tk1[0], rel=1e-10) and k == pytest.approx(k1, rel=1e-10)
    assert k[0] > 0 and Tk[0] != T  # the turbulent residual got a gain: the binned part was exercised
    # every summary of the long log is the size of the short one's, but the few samples gathered
    # at the end of a selection (at most GATHER of all logs together)
    for name, (a, b) in corpus.calls:
        if name == "_within":
            assert a + b <= 64 * 3  # GATHER, for each of the 3 residuals' eta at most
        else:
            assert a == b, name
    assert {name for name, _ in corpus.calls} >= {"_c_moments", "_counts", "_within", "_bin_max"}


def test_airspeed_summaries_do_not_grow_with_the_flight(monkeypatch):
    """The airspeed fits on two flights, one ten times the other's length: every summary of the
    long flight holds as many numbers as the short one's, but a LogSums (bins of log x: the
    samples' range, not their number) and the few samples of the end of a selection."""
    from synthetic_flights import synthetic_flight

    from groundfdi.calibrate.airspeed_fits import calibrate_runs
    from groundfdi.methods.weibull_threshold import ORDER
    from groundfdi.profile import load_profile

    monkeypatch.setattr(pooled, "GATHER", 64)
    base = load_profile("banshee").pipelines["airspeed"]
    corpus = Recording()
    res = calibrate_runs(corpus, lambda prm, first: [synthetic_flight(1, 3_000), synthetic_flight(2, 30_000)],
                         base, 0.01)
    assert res.values["pipelines.airspeed.level_k"] > 0 and len(res.per_flight) == 2
    names = {name for name, _ in corpus.calls}
    assert {"_lag_sums", "_second_pass", "_log_sums", "_level", "_extremes", "_counts", "_within"} <= names
    for name, (a, b) in corpus.calls:
        if name == "_within":
            assert a + b <= 64 * 2  # GATHER for each of at most two ranks
        elif name == "_log_sums":
            assert b <= a + 2 * 2 * (ORDER + 1)  # a bin more or less at either end of the range
        else:
            assert a == b, name
