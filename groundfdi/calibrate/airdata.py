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


def fit_turbulence_thresholds(
    C: np.ndarray, dC: np.ndarray, I2: np.ndarray, hours: float, pfa_per_hour: float, window: int, dt: float,
    margin: float = 1.25, calm_quantile: float = 0.5, bins: int = 10,
) -> tuple[list[float], list[float], list[float]]:
    """Thresholds that follow the turbulence index, T_i(I^2) = T_i + k_i I^2, and eta_i.

    T_i and eta_i are ``fit_thresholds`` on the calm samples (I^2 up to its ``calm_quantile``):
    calm air keeps the sensitivity its own noise allows. Above that the samples are cut into
    ``bins`` equal-count bins of I^2; k_i is the smallest gain that puts ``margin`` times the
    largest C_ii of every bin below the threshold at the bin's lowest I^2 (the threshold grows
    with I^2, so every sample of the bin is below it): ``k_i = max_bins (margin max C - T_i) /
    I^2_low``, 0 when calm T_i already covers them.
    """
    ok = np.isfinite(I2) & np.all(np.isfinite(C), axis=1)
    C, dC, I2 = C[ok], dC[ok], I2[ok]
    if C.shape[0] < 10 * bins:
        raise ValueError("no fault-free data")
    cut = float(np.quantile(I2, calm_quantile))
    calm = I2 <= cut
    T, eta = fit_thresholds(C[calm], dC[calm], hours * float(calm.mean()), pfa_per_hour, window, dt,
                            margin=margin)
    rough = np.flatnonzero(~calm)
    order = rough[np.argsort(I2[rough])]
    k = [0.0, 0.0, 0.0]
    for part in np.array_split(order, bins):
        if part.size == 0:
            continue
        lo = max(float(I2[part[0]]), 1e-12)
        for i in range(3):
            k[i] = max(k[i], (margin * float(C[part, i].max()) - T[i]) / lo)
    return T, eta, k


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
    fdi_off = replace(params, threshold=[1e30, 1e30, 1e30], synthetic_angles=False)
    probe = replace(prof, run=["airdata"], pipelines={**prof.pipelines, "airdata": fdi_off})
    stats = [x for x in mapper(log_statistics, [(log, probe) for log in logs]) if x is not None]
    if not stats:
        raise ValueError("calibrate: no airdata series in the logs (is the profile's airdata running?)")
    Cs, dCs, I2s = [x[0] for x in stats], [x[1] for x in stats], [x[2] for x in stats]
    seconds, dts = sum(x[3] for x in stats), [x[4] for x in stats]
    C, dC = np.vstack(Cs), np.vstack(dCs)
    dt = float(np.median(dts))
    values: dict[str, list[float]] = {}
    if params.adapt_thresholds:
        T, eta, k = fit_turbulence_thresholds(C, dC, np.concatenate(I2s), seconds / 3600.0, pfa_per_hour,
                                              params.window, dt)
        values["pipelines.airdata.turbulence_gain"] = k
    else:
        T, eta = fit_thresholds(C, dC, seconds / 3600.0, pfa_per_hour, params.window, dt)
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
                     f"eta = {eta[i]:.3g} (was {params.eta[i]:.3g}); max C seen {np.max(C[:, i]):.4g}"
                     + (f"; + {values['pipelines.airdata.turbulence_gain'][i]:.4g} I^2" if params.adapt_thresholds
                        else ""))
    return "\n".join(lines + synth_lines)
