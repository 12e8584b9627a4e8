"""Calibration of the ``airdata`` pipeline (``groundfdi calibrate --pipeline airdata``): the
thresholds T and eta of Lu et al.'s fault detection, fitted on fault-free logs."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..pipelines.airdata import SERIES_SUFFIX, AirdataParams
from . import register, serial_map
from .driver import record_log
from .pooled import Corpus, InProcess, Moments, pooled_quantiles, pooled_ranks, pooled_span


def fit_thresholds(
    C: np.ndarray, dC: np.ndarray, hours: float, pfa_per_hour: float, window: int, dt: float,
    eta_quantile: float = 0.9, margin: float = 1.25,
) -> tuple[list[float], list[float]]:
    """Thresholds T_i and eta_i from fault-free samples of C_ii (n, 3) and Delta C_ii (n, 3):
    ``pooled_thresholds`` of one log holding them."""
    if hours <= 0:
        raise ValueError("no fault-free data")
    kept = [(np.asarray(C, dtype=float), np.asarray(dC, dtype=float), np.zeros(len(C)), 0.0, 0.0)]
    return pooled_thresholds(InProcess(), kept, None, pfa_per_hour, window, dt, eta_quantile, margin)


def pooled_thresholds(corpus: Corpus, kept: Sequence[Any], cut: float | None, pfa_per_hour: float, window: int,
                      dt: float, eta_quantile: float = 0.9, margin: float = 1.25) -> tuple[list[float], list[float]]:
    """Thresholds T_i and eta_i from the fault-free samples of C_ii and Delta C_ii of the kept logs
    (``log_statistics``; with ``cut`` only the rows of turbulence index I^2 <= cut).

    C_ii is a window mean of N squared innovations, so a scaled chi-square (a gamma law) fits its
    distribution; the shape and scale come from the sample mean and variance (moments, robust to
    the samples' overlap; pooled over the logs exactly). With one independent window per N dt
    seconds, a false-alarm rate of ``pfa_per_hour`` is an exceedance probability p = pfa_per_hour
    N dt / 3600 per window, and ``T_i`` is the gamma quantile 1 - p, never below ``margin`` times
    the largest C_ii seen. ``eta_i`` is the ``eta_quantile`` of |Delta C_ii| (an exact quantile of
    the pooled samples, ``pooled_quantiles``): the initial update then ends within a few steps of
    reaching the fault-free steady state.
    """
    from scipy.stats import gamma

    p = min(max(pfa_per_hour * window * dt / 3600.0, 1e-300), 0.5)
    moments = _pooled_moments(corpus, kept, cut)
    T, eta = [], []
    for i in range(3):
        mo = moments[i]
        if mo is None:
            raise ValueError("no fault-free data")
        m, var = mo.mean, mo.var
        k = m * m / var if var > 0 else 1e6
        q = float(gamma.isf(p, k, scale=var / m if m > 0 else 1.0))
        T.append(max(q, margin * mo.max))
        eta.append(pooled_quantiles(corpus, kept, _abs_dC, (cut, i), [eta_quantile])[0])
    return T, eta


def log_statistics(log: Path, probe: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float] | None:
    """One log's part of the fit: (C_ii (n, 3), Delta C_ii (n, 3), turbulence index I^2 (n,), seconds,
    median step) over the samples with the filter in its normal mode, replayed with ``probe``; None
    if it has too few."""
    s = record_log(log, probe).series.get("airdata")
    if not s or "C_V" not in s:
        return None
    ok = (s["mode"] >= 1) & np.isfinite(s["C_V"])
    if ok.sum() < 10:
        return None
    t = s["t"][ok]
    return (np.column_stack([s["C_V"][ok], s["C_alpha"][ok], s["C_beta"][ok]]),
            np.column_stack([s["dC_V"][ok], s["dC_alpha"][ok], s["dC_beta"][ok]]),
            s["turb"][ok], float(t[-1] - t[0]), float(np.median(np.diff(t))))



# --- what a log's kept statistics give (run where they are kept; None: a log with too few samples) ---

Stats = tuple[np.ndarray, np.ndarray, np.ndarray, float, float] | None


def _rows(st: Stats, cut: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(C, Delta C) of every row, or with ``cut`` of the calm rows (I^2 finite and <= cut, C finite)."""
    if st is None:
        return np.zeros((0, 3)), np.zeros((0, 3))
    C, dC, I2 = st[0], st[1], st[2]
    if cut is None:
        return C, dC
    calm = _ok(st) & (I2 <= cut)
    return C[calm], dC[calm]


def _ok(st: Stats) -> np.ndarray:
    assert st is not None
    return np.isfinite(st[2]) & np.all(np.isfinite(st[0]), axis=1)


def _facts(st: Stats) -> tuple[float, float, int] | None:
    return None if st is None else (st[3], st[4], int(_ok(st).sum()))


def _c_moments(st: Stats, cut: float | None) -> list[Moments | None]:
    C = _rows(st, cut)[0]
    return [Moments.of(C[:, i][np.isfinite(C[:, i])]) for i in range(3)]


def _abs_dC(st: Stats, cut: float | None, i: int) -> np.ndarray:
    d = _rows(st, cut)[1][:, i]
    return np.abs(d[np.isfinite(d)])


def _turbulence(st: Stats, above: float | None) -> np.ndarray:
    """I^2 of the rows fitted (finite I^2 and C), or only those above ``above``."""
    if st is None:
        return np.zeros(0)
    I2 = st[2][_ok(st)]
    return I2 if above is None else I2[I2 > above]


def _bin_max(st: Stats, cut: float, lows: np.ndarray) -> np.ndarray:
    """Largest C_ii (bins, 3) of the rows above ``cut`` in each I^2 bin [lows[b], lows[b + 1])."""
    out = np.full((lows.size, 3), -np.inf)
    if st is None:
        return out
    ok = _ok(st)
    C, I2 = st[0][ok], st[2][ok]
    rough = I2 > cut
    b = np.searchsorted(lows, I2[rough], side="right") - 1
    inside = b >= 0
    np.maximum.at(out, b[inside], C[rough][inside])
    return out


def _pooled_moments(corpus: Corpus, kept: Sequence[Any], cut: float | None) -> list[Moments | None]:
    total: list[Moments | None] = [None, None, None]
    for part in corpus.each(_c_moments, kept, cut):
        total = [p if t is None else t.merge(p) for t, p in zip(total, part, strict=True)]
    return total


def fit_turbulence_thresholds(
    C: np.ndarray, dC: np.ndarray, I2: np.ndarray, hours: float, pfa_per_hour: float, window: int, dt: float,
    margin: float = 1.25, calm_quantile: float = 0.5, bins: int = 10,
) -> tuple[list[float], list[float], list[float]]:
    """``pooled_turbulence_thresholds`` of one log holding C_ii, Delta C_ii and I^2."""
    kept = [(np.asarray(C, dtype=float), np.asarray(dC, dtype=float), np.asarray(I2, dtype=float), 0.0, 0.0)]
    return pooled_turbulence_thresholds(InProcess(), kept, pfa_per_hour, window, dt, margin, calm_quantile, bins)


def pooled_turbulence_thresholds(
    corpus: Corpus, kept: Sequence[Any], pfa_per_hour: float, window: int, dt: float,
    margin: float = 1.25, calm_quantile: float = 0.5, bins: int = 10,
) -> tuple[list[float], list[float], list[float]]:
    """Thresholds that follow the turbulence index, T_i(I^2) = T_i + k_i I^2, and eta_i.

    T_i and eta_i are ``pooled_thresholds`` on the calm samples (I^2 up to its ``calm_quantile``):
    calm air keeps the sensitivity its own noise allows. Above that the samples are cut into
    ``bins`` equal-count bins of I^2 (bin b starts at the sample of rank start_b among them, as
    ``numpy.array_split`` cuts the sorted samples; samples tied with a bin's first go in it); k_i
    is the smallest gain that puts ``margin`` times the largest C_ii of every bin below the
    threshold at the bin's lowest I^2 (the threshold grows with I^2, so every sample of the bin is
    below it): ``k_i = max_bins (margin max C - T_i) / I^2_low``, 0 when calm T_i already covers
    them. Every order statistic is exact over the pooled samples (``pooled_ranks``).
    """
    n = sum(f[2] for f in corpus.each(_facts, kept) if f is not None)
    if n < 10 * bins:
        raise ValueError("no fault-free data")
    cut = pooled_quantiles(corpus, kept, _turbulence, (None,), [calm_quantile])[0]
    T, eta = pooled_thresholds(corpus, kept, cut, pfa_per_hour, window, dt, margin=margin)
    rough = pooled_span(corpus, kept, _turbulence, (cut,))
    n_rough = rough[0]
    size, extra = divmod(n_rough, bins)
    sizes = [size + 1] * extra + [size] * (bins - extra)
    starts = [sum(sizes[:b]) for b in range(bins) if sizes[b] > 0]
    k = [0.0, 0.0, 0.0]
    if not starts:
        return T, eta, k
    lows = np.array(pooled_ranks(corpus, kept, _turbulence, (cut,), starts, rough))
    top = np.full((lows.size, 3), -np.inf)
    for part in corpus.each(_bin_max, kept, cut, lows):
        np.maximum(top, part, out=top)
    for b in range(lows.size):
        lo = max(float(lows[b]), 1e-12)
        for i in range(3):
            if np.isfinite(top[b, i]):
                k[i] = max(k[i], (margin * float(top[b, i]) - T[i]) / lo)
    return T, eta, k


@register("airdata")
def calibrate(logs: list[Path], profile_path: Path, out_path: Path, pfa_per_hour: float,
              mapper: Corpus = serial_map) -> str:
    """Fit ``threshold`` (T) and ``eta`` of ``[pipelines.airdata]`` to fault-free ``logs`` replayed
    with ``profile_path`` (FDI switched off, so the filter runs its normal UKF update throughout),
    write the calibrated profile to ``out_path``; returns a summary. ``log_statistics`` of each log
    is kept by ``mapper`` (this process, or the Dask workers); the pooled fits take fixed-size
    summaries of them (``pooled_thresholds``, ``pooled_turbulence_thresholds``)."""
    from ..profile import load_profile
    from ..profile.edit import set_values

    prof = load_profile(profile_path)
    if "airdata" not in prof.run:
        raise ValueError(f"{profile_path}: pipelines.run has no airdata")
    params: AirdataParams = prof.pipelines["airdata"]
    # collect C with the FDI switched off, so that no (false) flag changes the filter's updates
    fdi_off = replace(params, threshold=[1e30, 1e30, 1e30], synthetic_angles=False)
    probe = replace(prof, run=["airdata"], pipelines={**prof.pipelines, "airdata": fdi_off})
    kept = mapper.keep(log_statistics, [(log, probe) for log in logs])  # on the workers for fleet calibrate
    try:
        facts = [f for f in mapper.each(_facts, kept) if f is not None]
        if not facts:
            raise ValueError("calibrate: no airdata series in the logs (is the profile's airdata running?)")
        seconds, dt = sum(f[0] for f in facts), float(np.median([f[1] for f in facts]))
        values: dict[str, list[float]] = {}
        if params.adapt_thresholds:
            T, eta, k = pooled_turbulence_thresholds(mapper, kept, pfa_per_hour, params.window, dt)
            values["pipelines.airdata.turbulence_gain"] = k
        else:
            T, eta = pooled_thresholds(mapper, kept, None, pfa_per_hour, params.window, dt)
        seen = [m.max if m is not None else float("nan") for m in _pooled_moments(mapper, kept, None)]
    finally:
        mapper.drop(kept)
    note = (f"calibrated on {len(logs)} fault-free log(s), {seconds / 3600:.2f} h, "
            f"{pfa_per_hour:g} false alarms/h")
    values |= {"pipelines.airdata.threshold": T, "pipelines.airdata.eta": eta}
    synth_lines: list[str] = []
    if params.synthetic_angles:
        from .airdata_synthetic import fit as fit_synthetic

        synth, synth_lines = fit_synthetic(logs, probe, params, mapper)
        values |= synth
    set_values(profile_path, out_path, values, note)
    lines = [f"airdata: {note}"]
    for i, suf in enumerate(SERIES_SUFFIX):
        lines.append(f"  {suf:6s} T = {T[i]:.4g} (was {params.threshold[i]:.4g}), "
                     f"eta = {eta[i]:.3g} (was {params.eta[i]:.3g}); max C seen {seen[i]:.4g}"
                     + (f"; + {values['pipelines.airdata.turbulence_gain'][i]:.4g} I^2" if params.adapt_thresholds
                        else ""))
    return "\n".join(lines + synth_lines)
