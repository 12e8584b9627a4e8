"""Calibration of the ``airdata`` pipeline's synthetic angles (``synthetic_angles = true``): the
vane models of ``methods.synthetic_angles``, then their thresholds, on fault-free logs. Each log's
part is of fixed size (sums of products, maxima), so the pooled fit holds no log in memory and is
the same however the logs are mapped.

1. Replay with the coefficients empty (the pipeline records its smoothed regressors and vane
   readings): per model the sums X^T X, X^T y, y^T y, the regressor noise, and Z^T X, Z^T y of
   the flight path's instruments, over the armed samples (``settle_s`` after the filter's start,
   in its normal mode); pooled and solved by ``solve_models``; ``sigma_path`` is the RMS of the
   flight-path model's residual.
2. Replay with the fitted coefficients and no thresholds: the deviations as the pipeline forms
   them. ``T_alpha = margin max |d_lift|`` over the armed samples in which the flight path does
   not contradict the lift (the lift model's own deviations, without the flaps' that the gate
   blocks; a first version took only the samples the gate passed, and a gust on the flight path
   of a held-out climb opened the gate on a 0.9 deg lift deviation above its 0.5 deg T), at least
   ``LIFT_Z`` RMS of those,
   ``T_beta = margin max |d_side|`` over all armed samples (the largest fault-free deviation the
   test could have flagged, as ``fit_thresholds`` bounds T from below).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..methods.synthetic_angles import N_COEF, solve_models
from ..pipelines.airdata import AirdataParams
from . import Mapper
from .driver import record_log

MODELS = ("lift", "path", "side")
MARGIN = 1.25  # T above the largest fault-free deviation (as fit_thresholds' margin)
LIFT_Z = 4.0  # T_alpha at least this many RMS of the fault-free lift deviation (few samples pass the gate)
MIN_SAMPLES = 500  # per model, over all logs (10 s at 50 Hz)
SUMS = ("xx", "xy", "yy", "n", "noise", "zx", "zy")


def _armed(log: Path, probe: Any, need: str) -> tuple[dict[str, np.ndarray], np.ndarray] | None:
    s = record_log(log, probe).series.get("airdata")
    if not s or need not in s:
        return None
    return s, (s["mode"] >= 1) & (s["syn_armed"] > 0)


def model_sums(log: Path, probe: Any) -> dict[str, np.ndarray] | None:
    """The log's fixed-size part of step 1 (module docstring); None without armed samples."""
    got = _armed(log, probe, "x1_lift")
    if got is None:
        return None
    s, ok = got
    cols = {name: np.column_stack([np.ones(int(ok.sum()))] + [s[f"x{j}_{name}"][ok] for j in range(1, N_COEF)])
            for name in MODELS}
    ys = {name: s[f"y_{name}"][ok] for name in MODELS}
    good = np.isfinite(s["noise_x"][ok])
    for name in MODELS:
        good &= np.all(np.isfinite(cols[name]), axis=1) & np.isfinite(ys[name])
    X = np.stack([cols[n][good] for n in MODELS])  # (3, n, 4)
    Y = np.stack([ys[n][good] for n in MODELS])  # (3, n)
    noise = float(s["noise_x"][ok][good].sum())
    return {"xx": np.einsum("kni,knj->kij", X, X), "xy": np.einsum("kni,kn->ki", X, Y),
            "yy": np.einsum("kn,kn->k", Y, Y), "n": np.full(3, float(good.sum())),
            "noise": np.array([noise, 0.0, noise]), "zx": X[0].T @ X[1], "zy": X[0].T @ Y[1]}


def deviation_maxima(log: Path, probe: Any) -> np.ndarray | None:
    """[max |d_lift|, max |d_side|, sum d_lift^2, n] over the armed samples (the lift's where the
    flight path does not say the configuration changed)."""
    got = _armed(log, probe, "d_lift")
    if got is None:
        return None
    s, ok = got
    dl, ds = s["d_lift"][ok], s["d_side"][ok]
    # the lift's own deviations: not where the flight path says the configuration changed (flaps:
    # the baseline re-bases there and the gate blocks), everywhere else, whether the gate passed
    # or not (a gust on the flight path can open the gate at any of them)
    fin = np.isfinite(dl) & (s["llr_path"][ok] >= -probe.pipelines["airdata"].synthetic_margin)
    dg, ds = np.abs(dl[fin]), np.abs(ds[np.isfinite(ds)])
    return np.array([dg.max() if dg.size else 0.0, ds.max() if ds.size else 0.0,
                     float(dl[fin] @ dl[fin]), float(fin.sum())])


def fit(logs: list[Path], probe: Any, params: AirdataParams, mapper: Mapper) -> tuple[dict[str, Any], list[str]]:
    """Profile values (``pipelines.airdata.synthetic_*``) and report lines (module docstring)."""
    base = probe.pipelines["airdata"]
    fitting = replace(probe, pipelines={**probe.pipelines, "airdata": replace(base, synthetic_angles=True,
                                                                              synthetic_coef=[])})
    parts = [x for x in mapper(model_sums, [(log, fitting) for log in logs]) if x is not None]
    tot = {k: sum(p[k] for p in parts) for k in SUMS} if parts else {}
    n = int(tot["n"][0]) if parts else 0
    if n < MIN_SAMPLES:
        raise ValueError(f"calibrate: {n} samples in flight for the synthetic angles (needs {MIN_SAMPLES}; "
                         "do the logs have the vanes, the IMU and GPS velocity?)")
    coef = solve_models(tot["xx"], tot["xy"], tot["noise"], tot["zx"], tot["zy"])
    c = coef[1]
    ss = float(tot["yy"][1] - 2.0 * c @ tot["xy"][1] + c @ tot["xx"][1] @ c)
    sigma_path = max(float(np.sqrt(max(ss, 0.0) / n)), 1e-6)
    lines = [f"  synthetic {name:4s} model: " + ", ".join(f"{v:.4g}" for v in coef[k]) for k, name in enumerate(MODELS)]
    flat = [float(v) for v in coef.ravel()]
    judged = replace(probe, pipelines={**probe.pipelines, "airdata": replace(
        base, synthetic_angles=True, synthetic_coef=flat, synthetic_threshold=[1e30, 1e30],
        synthetic_sigma_path=sigma_path)})
    devs = [x for x in mapper(deviation_maxima, [(log, judged) for log in logs]) if x is not None]
    if not devs:
        raise ValueError("calibrate: no synthetic-angle deviations in flight (no vanes?)")
    d = np.array(devs)
    rms_lift = float(np.sqrt(d[:, 2].sum() / max(d[:, 3].sum(), 1.0)))
    t_alpha = max(MARGIN * float(d[:, 0].max()), LIFT_Z * rms_lift)
    t_beta = max(MARGIN * float(d[:, 1].max()), 1e-4)
    lines.append(f"  synthetic thresholds ({n} samples): alpha {np.degrees(t_alpha):.2f} deg ({MARGIN:g} x the "
                 f"largest fault-free lift deviation outside configuration changes, at least {LIFT_Z:g} x its RMS "
                 f"{np.degrees(rms_lift):.2f} deg), beta {np.degrees(t_beta):.2f} deg ({MARGIN:g} x the largest); "
                 f"flight-path spread {np.degrees(sigma_path):.2f} deg")
    values = {"pipelines.airdata.synthetic_coef": flat,
              "pipelines.airdata.synthetic_threshold": [t_alpha, t_beta],
              "pipelines.airdata.synthetic_sigma_path": sigma_path}
    return values, lines
