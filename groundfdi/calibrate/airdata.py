"""Calibration of the ``airdata`` pipeline (``groundfdi calibrate --pipeline airdata``): the
thresholds T and eta of Lu et al.'s fault detection, fitted on fault-free logs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..pipelines.airdata import SERIES_SUFFIX, AirdataParams
from . import Mapper, register, serial_map
from .driver import record_log


def fit_thresholds(
    C: np.ndarray, dC: np.ndarray, hours: float, pfa_per_hour: float, window: int, dt: float,
    eta_quantile: float = 0.9, margin: float = 1.25,
) -> tuple[list[float], list[float]]:
    """Thresholds T_i and eta_i from fault-free samples of C_ii (n, 3) and Delta C_ii (n, 3).

    C_ii is a window mean of N squared innovations, so a scaled chi-square (a gamma law) fits its
    distribution; the shape and scale come from the sample mean and variance (moments, robust to
    the samples' overlap). With one independent window per N dt seconds, a false-alarm rate of
    ``pfa_per_hour`` is an exceedance probability p = pfa_per_hour N dt / 3600 per window, and
    ``T_i`` is the gamma quantile 1 - p, never below ``margin`` times the largest C_ii seen.
    ``eta_i`` is the ``eta_quantile`` of |Delta C_ii|: the initial update then ends within a few
    steps of reaching the fault-free steady state.
    """
    from scipy.stats import gamma

    if hours <= 0:
        raise ValueError("no fault-free data")
    p = min(max(pfa_per_hour * window * dt / 3600.0, 1e-300), 0.5)
    T, eta = [], []
    for i in range(3):
        c = C[:, i][np.isfinite(C[:, i])]
        m, var = float(np.mean(c)), float(np.var(c))
        k = m * m / var if var > 0 else 1e6
        q = float(gamma.isf(p, k, scale=var / m if m > 0 else 1.0))
        T.append(max(q, margin * float(np.max(c))))
        d = np.abs(dC[:, i][np.isfinite(dC[:, i])])
        eta.append(float(np.quantile(d, eta_quantile)))
    return T, eta


def log_statistics(log: Path, probe: Any) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """One log's part of the fit: (C_ii (n, 3), Delta C_ii (n, 3), seconds, median step) over the
    samples with the filter in its normal mode, replayed with ``probe``; None if it has too few."""
    s = record_log(log, probe).series.get("airdata")
    if not s or "C_V" not in s:
        return None
    ok = (s["mode"] >= 1) & np.isfinite(s["C_V"])
    if ok.sum() < 10:
        return None
    t = s["t"][ok]
    return (np.column_stack([s["C_V"][ok], s["C_alpha"][ok], s["C_beta"][ok]]),
            np.column_stack([s["dC_V"][ok], s["dC_alpha"][ok], s["dC_beta"][ok]]),
            float(t[-1] - t[0]), float(np.median(np.diff(t))))


@register("airdata")
def calibrate(logs: list[Path], profile_path: Path, out_path: Path, pfa_per_hour: float,
              mapper: Mapper = serial_map) -> str:
    """Fit ``threshold`` (T) and ``eta`` of ``[pipelines.airdata]`` to fault-free ``logs`` replayed
    with ``profile_path`` (FDI switched off, so the filter runs its normal UKF update throughout),
    write the calibrated profile to ``out_path``; returns a summary. ``log_statistics`` of each log
    goes through ``mapper``; the pooled fit is ``fit_thresholds``."""
    from ..profile import load_profile
    from ..profile.edit import set_values

    prof = load_profile(profile_path)
    if "airdata" not in prof.run:
        raise ValueError(f"{profile_path}: pipelines.run has no airdata")
    params: AirdataParams = prof.pipelines["airdata"]
    # collect C with the FDI switched off, so that no (false) flag changes the filter's updates
    probe = replace(prof, run=["airdata"], pipelines={**prof.pipelines,
                                                      "airdata": replace(params, threshold=[1e30, 1e30, 1e30])})
    stats = [x for x in mapper(log_statistics, [(log, probe) for log in logs]) if x is not None]
    if not stats:
        raise ValueError("calibrate: no airdata series in the logs (is the profile's airdata running?)")
    Cs, dCs = [x[0] for x in stats], [x[1] for x in stats]
    seconds, dts = sum(x[2] for x in stats), [x[3] for x in stats]
    C, dC = np.vstack(Cs), np.vstack(dCs)
    T, eta = fit_thresholds(C, dC, seconds / 3600.0, pfa_per_hour, params.window, float(np.median(dts)))
    note = (f"calibrated on {len(logs)} fault-free log(s), {seconds / 3600:.2f} h, "
            f"{pfa_per_hour:g} false alarms/h")
    set_values(profile_path, out_path, {"pipelines.airdata.threshold": T, "pipelines.airdata.eta": eta},
               note)
    lines = [f"airdata: {note}"]
    for i, suf in enumerate(SERIES_SUFFIX):
        lines.append(f"  {suf:6s} T = {T[i]:.4g} (was {params.threshold[i]:.4g}), "
                     f"eta = {eta[i]:.3g} (was {params.eta[i]:.3g}); max C seen {np.max(C[:, i]):.4g}")
    return "\n".join(lines)
