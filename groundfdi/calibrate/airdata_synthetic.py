"""Calibration of the ``airdata`` pipeline's synthetic angles (``synthetic_angles = true``): the
vane models of ``methods.synthetic_angles`` by least squares, then their thresholds, on fault-free
logs. Each log's part is of fixed size (normal equations, maxima, sums), so the pooled fit holds
no log in memory and is the same however the logs are mapped.

1. Replay with the coefficients empty (the pipeline records the regressors and the vane readings
   in its normal mode): per model X^T X (4, 4), X^T y (4,), the sample count; pooled and solved.
2. Replay with the fitted coefficients and no thresholds: the deviations d_lift, d_path, d_side
   as the pipeline forms them; ``T_alpha = margin max |d_lift|``, ``T_beta = margin max |d_side|``
   (the largest fault-free deviation seen, as ``fit_thresholds`` bounds T from below) and
   ``sigma_path`` the RMS of d_path.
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
MIN_SAMPLES = 500  # per model, over all logs (10 s at 50 Hz)


def _airdata_series(log: Path, probe: Any) -> dict[str, np.ndarray] | None:
    s = record_log(log, probe).series.get("airdata")
    if not s or "mode" not in s:
        return None
    return s


def normal_equations(log: Path, probe: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """Per model [X^T X | X^T y] (3, 4, 5) over the log's normal-mode samples and the summed
    accelerometer-noise variance of the x column (3,) (none in the flight path's); None without any."""
    s = _airdata_series(log, probe)
    if s is None or "x1_lift" not in s:
        return None
    ok = s["mode"] >= 1
    out = np.zeros((3, N_COEF, N_COEF + 1))
    noise = np.zeros(3)
    for k, name in enumerate(MODELS):
        X = np.column_stack([np.ones(ok.sum())] + [s[f"x{j}_{name}"][ok] for j in range(1, N_COEF)])
        y = s[f"y_{name}"][ok]
        good = np.all(np.isfinite(X), axis=1) & np.isfinite(y)
        X, y = X[good], y[good]
        out[k, :, :N_COEF] = X.T @ X
        out[k, :, N_COEF] = X.T @ y
        if name != "path":
            noise[k] = float(np.nansum(s["noise_x"][ok][good]))
    return out, noise


def deviation_summary(log: Path, probe: Any) -> np.ndarray | None:
    """[max |d_lift|, max |d_side|, sum d_path^2, n_path] over the log's normal-mode samples."""
    s = _airdata_series(log, probe)
    if s is None or "d_lift" not in s:
        return None
    ok = s["mode"] >= 1
    dl, dp, ds = (s[k][ok] for k in ("d_lift", "d_path", "d_side"))
    dl, ds, dp = dl[np.isfinite(dl)], ds[np.isfinite(ds)], dp[np.isfinite(dp)]
    if dl.size == 0:
        return None
    return np.array([np.abs(dl).max(), np.abs(ds).max() if ds.size else 0.0, float(dp @ dp), dp.size])


def fit(logs: list[Path], probe: Any, params: AirdataParams, mapper: Mapper) -> tuple[dict[str, Any], list[str]]:
    """Profile values (``pipelines.airdata.synthetic_*``) and report lines (module docstring)."""
    base = probe.pipelines["airdata"]
    fitting = replace(probe, pipelines={**probe.pipelines, "airdata": replace(base, synthetic_angles=True,
                                                                              synthetic_coef=[])})
    parts = [x for x in mapper(normal_equations, [(log, fitting) for log in logs]) if x is not None]
    if not parts:
        raise ValueError("calibrate: no vane, IMU and GPS samples in flight for the synthetic angles")
    ne, noise = sum(p[0] for p in parts), sum(p[1] for p in parts)
    lines = []
    for k, name in enumerate(MODELS):
        n = int(round(ne[k, 0, 0]))
        if n < MIN_SAMPLES:
            raise ValueError(f"calibrate: {n} samples for the {name} model of the synthetic angles "
                             f"(needs {MIN_SAMPLES}; is there GPS and are the vanes sent?)")
    solved = solve_models(ne, noise)
    coef = [float(v) for v in solved.ravel()]
    for k, name in enumerate(MODELS):
        lines.append(f"  synthetic {name:4s} model: " + ", ".join(f"{v:.4g}" for v in solved[k])
                     + f" ({int(round(ne[k, 0, 0]))} samples)")
    judged = replace(probe, pipelines={**probe.pipelines, "airdata": replace(
        base, synthetic_angles=True, synthetic_coef=coef, synthetic_threshold=[1e30, 1e30])})
    devs = [x for x in mapper(deviation_summary, [(log, judged) for log in logs]) if x is not None]
    if not devs:
        raise ValueError("calibrate: no synthetic-angle deviations (no vanes in flight?)")
    d = np.array(devs)
    t_alpha, t_beta = MARGIN * float(d[:, 0].max()), MARGIN * float(d[:, 1].max())
    sigma_path = float(np.sqrt(d[:, 2].sum() / max(d[:, 3].sum(), 1.0)))
    lines.append(f"  synthetic thresholds: alpha {np.degrees(t_alpha):.2f} deg, beta {np.degrees(t_beta):.2f} deg "
                 f"(1.25 x the largest fault-free deviation); flight-path spread {np.degrees(sigma_path):.2f} deg")
    values = {"pipelines.airdata.synthetic_coef": coef,
              "pipelines.airdata.synthetic_threshold": [t_alpha, t_beta],
              "pipelines.airdata.synthetic_sigma_path": max(sigma_path, 1e-6)}
    return values, lines
