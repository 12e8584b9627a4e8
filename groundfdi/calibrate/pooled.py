"""Pooled statistics over many logs in bounded memory: what a calibration's fits need of all the
samples of all the flights, without the samples in one place.

A calibration keeps each log's per-sample data where it was computed (``Corpus.keep``: in this
process for ``groundfdi calibrate``, on the Dask workers for ``fleet calibrate``) and asks it
for fixed-size summaries (``Corpus.each``), which it merges as they arrive:

- moments and extremes (``Moments``: count, mean, variance, largest) merge exactly (Chan's
  pairwise update), one log after another;
- a quantile of the pooled samples is an order statistic, which no fixed-size summary gives;
  ``pooled_quantiles`` selects it exactly by rounds over the kept data: each log counts its
  samples below ``BINS`` edges of the interval known to hold the wanted rank, the client sums the
  counts and narrows the interval to the bin holding the rank, until at most ``GATHER`` samples
  of all logs together lie in it; those come back and are sorted. The result is the value
  ``numpy.quantile`` (or ``numpy.median``) gives on the concatenated samples, bit for bit.

Both calibrate commands run this same code, so the serial and the fleet fits cannot drift.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..methods.weibull_threshold import LogSums, WeibullFit, fit_weibull_tail_sums

#: edges per interval and round of the selection: a summary is BINS + 1 counts per wanted rank
BINS = 256
#: the selection stops narrowing when at most this many samples (of all logs) are in the interval
GATHER = 4096

#: ``values(data, *extra, *own)`` -> the 1-D float array of one log's samples a quantile is taken of
#: (``own``: that log's own arguments, ``per_log``); NaN samples make the quantile NaN, as in numpy
Values = Callable[..., np.ndarray]


class Corpus(Protocol):
    """Where each log's data is kept, and the map of a function over it."""

    def __call__(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
        """``[fn(*a) for a in args]`` (results brought back)."""

    def keep(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
        """``fn(*a)`` for each ``a``, kept where computed; handles in the order of ``args``."""

    def each(self, fn: Callable[..., Any], kept: Sequence[Any], *extra: Any,
             per_log: Sequence[tuple[Any, ...]] | None = None) -> Iterator[Any]:
        """``fn(data, *extra, *per_log[i])`` for each kept data i, brought back one by one in order."""

    def drop(self, kept: Sequence[Any]) -> None:
        """Forget the kept data."""


class InProcess:
    """The corpus of ``groundfdi calibrate``: every log's data in this process."""

    def __call__(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
        return [fn(*a) for a in args]

    def keep(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
        return [fn(*a) for a in args]

    def each(self, fn: Callable[..., Any], kept: Sequence[Any], *extra: Any,
             per_log: Sequence[tuple[Any, ...]] | None = None) -> Iterator[Any]:
        own = per_log if per_log is not None else [()] * len(kept)
        return (fn(d, *extra, *o) for d, o in zip(kept, own, strict=True))

    def drop(self, kept: Sequence[Any]) -> None:
        return None


@dataclass(frozen=True)
class Moments:
    """Count, mean, (population) variance and largest value of samples; ``merge`` pools two sets
    as if their samples had been concatenated (exact up to rounding)."""

    n: int
    mean: float
    var: float
    max: float

    @staticmethod
    def of(x: np.ndarray) -> Moments | None:
        if x.size == 0:
            return None
        return Moments(int(x.size), float(np.mean(x)), float(np.var(x)), float(np.max(x)))

    def merge(self, other: Moments | None) -> Moments:
        if other is None:
            return self
        n = self.n + other.n
        delta = other.mean - self.mean
        mean = self.mean + delta * other.n / n
        m2 = self.var * self.n + other.var * other.n + delta * delta * self.n * other.n / n
        return Moments(n, mean, m2 / n, max(self.max, other.max))


def merge_all(parts: Iterator[Moments | None]) -> Moments | None:
    """The pooled moments of a stream of per-log ones (None: a log without samples)."""
    total: Moments | None = None
    for m in parts:
        total = m if total is None else total.merge(m)
    return total


def _lerp(a: float, b: float, t: float) -> float:
    """numpy's interpolation of quantile (the same operations, so the same bits)."""
    d = b - a
    return b - d * (1.0 - t) if t >= 0.5 else a + d * t


# --- the per-log side of the selection (run where the data is kept) ---

def _span(data: Any, values: Values, extra: tuple[Any, ...], *own: Any) -> tuple[int, float, float, int]:
    v = values(data, *extra, *own)
    nan = np.isnan(v)
    v = v[~nan]
    return (int(v.size), float(v.min()), float(v.max()), int(nan.sum())) if v.size else (0, math.inf, -math.inf,
                                                                                          int(nan.sum()))


def _counts(data: Any, values: Values, extra: tuple[Any, ...], edges: list[np.ndarray], *own: Any) -> list[np.ndarray]:
    v = np.sort(values(data, *extra, *own))  # NaN last: never below an edge
    return [np.searchsorted(v, e, side="left") for e in edges]


def _within(data: Any, values: Values, extra: tuple[Any, ...], spans: list[tuple[float, float]],
            *own: Any) -> list[np.ndarray]:
    v = values(data, *extra, *own)
    return [v[(v >= lo) & (v < hi)] for lo, hi in spans]


@dataclass
class _Rank:
    """The search for the sample of rank ``r`` (0-based) of the pooled sorted samples: it lies in
    [lo, hi), above ``below`` samples, with ``inside`` samples in the interval."""

    r: int
    lo: float
    hi: float
    below: int
    inside: int
    value: float | None = None

    def edges(self) -> np.ndarray:
        # nextafter(lo) is an edge: a round that keeps [lo, nextafter(lo)) has found the value lo
        e = np.linspace(self.lo, self.hi, BINS + 1)
        return np.unique(np.concatenate([e, [self.lo, np.nextafter(self.lo, math.inf), self.hi]]))

    def narrow(self, edges: np.ndarray, counts: np.ndarray) -> None:
        j = int(np.searchsorted(counts, self.r, side="right")) - 1  # counts[j] <= r < counts[j + 1]
        self.lo, self.hi = float(edges[j]), float(edges[j + 1])
        self.below, self.inside = int(counts[j]), int(counts[j + 1] - counts[j])
        if self.hi == np.nextafter(self.lo, math.inf):
            self.value = self.lo


def pooled_ranks(corpus: Corpus, kept: Sequence[Any], values: Values, extra: tuple[Any, ...],
                 ranks: Sequence[int], span: tuple[int, float, float, int] | None = None,
                 per_log: Sequence[tuple[Any, ...]] | None = None) -> list[float]:
    """The samples of the given ranks (0-based) in the sorted concatenation of every log's
    ``values(data, *extra)`` but NaN."""
    n, lo, hi, _nan = span if span is not None else pooled_span(corpus, kept, values, extra, per_log)
    if any(not 0 <= r < n for r in ranks):
        raise ValueError(f"rank out of 0..{n - 1}")
    todo = {r: _Rank(r, lo, float(np.nextafter(hi, math.inf)), 0, n) for r in sorted(set(ranks))}
    while True:
        live = [s for s in todo.values() if s.value is None and s.inside > GATHER]
        if not live:
            break
        edges = [s.edges() for s in live]
        total = [np.zeros(e.size, dtype=np.int64) for e in edges]
        for part in corpus.each(_counts, kept, values, extra, edges, per_log=per_log):
            for acc, c in zip(total, part, strict=True):
                acc += c
        for s, e, c in zip(live, edges, total, strict=True):
            s.narrow(e, c)
    rest = [s for s in todo.values() if s.value is None]
    if rest:
        found: list[list[np.ndarray]] = [[] for _ in rest]
        for part in corpus.each(_within, kept, values, extra, [(s.lo, s.hi) for s in rest], per_log=per_log):
            for acc, v in zip(found, part, strict=True):
                acc.append(v)
        for s, parts in zip(rest, found, strict=True):
            s.value = float(np.sort(np.concatenate(parts))[s.r - s.below])
    return [float(todo[r].value) for r in ranks]  # type: ignore[arg-type]


def pooled_span(corpus: Corpus, kept: Sequence[Any], values: Values, extra: tuple[Any, ...],
                per_log: Sequence[tuple[Any, ...]] | None = None) -> tuple[int, float, float, int]:
    """(count, smallest, largest) of the pooled samples but NaN, and how many are NaN."""
    n, lo, hi, nans = 0, math.inf, -math.inf, 0
    for m, a, b, c in corpus.each(_span, kept, values, extra, per_log=per_log):
        n, lo, hi, nans = n + m, min(lo, a), max(hi, b), nans + c
    return n, lo, hi, nans


def pooled_quantiles(corpus: Corpus, kept: Sequence[Any], values: Values, extra: tuple[Any, ...],
                     qs: Sequence[float], per_log: Sequence[tuple[Any, ...]] | None = None) -> list[float]:
    """``numpy.quantile(concatenated samples, q)`` (linear interpolation) for each q of ``qs``."""
    span = pooled_span(corpus, kept, values, extra, per_log)
    n = span[0]
    if span[3]:
        return [math.nan for _ in qs]
    if n == 0:
        raise ValueError("no samples to take a quantile of")
    plan = []
    for q in qs:
        h = (n - 1) * q
        i = int(math.floor(h))
        plan.append((i, n - 1 if h >= n - 1 else i + 1, h - i))
    ranks = sorted({r for i, j, _ in plan for r in (i, j)})
    got = dict(zip(ranks, pooled_ranks(corpus, kept, values, extra, ranks, span, per_log), strict=True))
    return [got[j] if i == j else _lerp(got[i], got[j], g) for i, j, g in plan]


def pooled_median(corpus: Corpus, kept: Sequence[Any], values: Values, extra: tuple[Any, ...],
                  per_log: Sequence[tuple[Any, ...]] | None = None) -> float:
    """``numpy.median`` of the concatenated samples."""
    span = pooled_span(corpus, kept, values, extra, per_log)
    n = span[0]
    if span[3]:
        return math.nan
    if n == 0:
        raise ValueError("no samples to take a median of")
    if n % 2:
        return pooled_ranks(corpus, kept, values, extra, [n // 2], span, per_log)[0]
    a, b = pooled_ranks(corpus, kept, values, extra, [n // 2 - 1, n // 2], span, per_log)
    return float(np.mean(np.array([a, b])))


def _log_sums(data: Any, values: Values, extra: tuple[Any, ...], u: float, *own: Any) -> tuple[LogSums, LogSums]:
    x = _floored(data, values, extra, *own)
    return LogSums.of(x), LogSums.of(x[x > u])


def _floored(data: Any, values: Values, extra: tuple[Any, ...], *own: Any) -> np.ndarray:
    """The finite samples, floored at 1e-9 (as ``fit_weibull_tail`` takes them)."""
    v = values(data, *extra, *own)
    return np.maximum(v[np.isfinite(v)], 1e-9)


def pooled_weibull_tail(corpus: Corpus, kept: Sequence[Any], values: Values, extra: tuple[Any, ...], tail: float,
                        n_eff: float | None = None, per_log: Sequence[tuple[Any, ...]] | None = None) -> WeibullFit:
    """``fit_weibull_tail`` of the concatenated samples (their finite part): the (1 - tail)
    quantile u exactly (``pooled_quantiles``), the likelihood's sums from merged ``LogSums``."""
    u = pooled_quantiles(corpus, kept, _floored, (values, extra), [1.0 - tail], per_log)[0]
    whole: LogSums | None = None
    hi: LogSums | None = None
    for w, h in corpus.each(_log_sums, kept, values, extra, u, per_log=per_log):
        whole, hi = (w, h) if whole is None or hi is None else (whole.merge(w), hi.merge(h))
    if whole is None or hi is None or whole.n == 0:
        raise ValueError("no samples to fit a Weibull tail to")
    return fit_weibull_tail_sums(whole, hi, u, n_eff)
