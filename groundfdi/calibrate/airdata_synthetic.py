"""Calibration of the ``airdata`` pipeline's synthetic angles (``synthetic_angles = true``): the
vane models of ``methods.synthetic_angles``, then their thresholds, on fault-free logs. Each log's
part is of fixed size (sums of products, maxima), so the pooled fit holds no log in memory and is
the same however the logs are mapped.

1. Replay with the coefficients empty (the pipeline records its smoothed regressors and vane
   readings): the envelope (range of x_L and alpha_path), and per model the sums X^T X, X^T y,
   y^T y, the regressor noise, and Z^T X, Z^T y of the flight path's instruments, over the armed
   samples (``settle_s`` after the filter's start, in its normal mode); pooled and solved by
   ``solve_models``; ``sigma_path`` is the RMS of the flight-path model's residual.
2. Replay with the fitted coefficients and no thresholds: the deviations as the pipeline forms
   them, d_lift over the armed samples in which the flight path does not contradict the lift (the
   lift model's own deviations, without the flaps' that the gate blocks; a first version took only
   the samples the gate passed, and a gust on the flight path of a held-out climb opened the gate
   on a 0.9 deg lift deviation above its 0.5 deg T), d_side over all armed samples. Per model the
   spread ``sigma(qbar)^2 = sigma_0^2 + c^2 / qbar^2`` (``spread``: d^2 on [1, 1 / qbar^2], non-
   negative least squares), the knee ``q = c / sigma_0``, and ``T = margin max |d| / sigma(qbar)
   sigma_0`` (the largest fault-free deviation the test could have flagged, as ``fit_thresholds``
   bounds T from below, now relative to the spread at its dynamic pressure), T_alpha at least
   ``LIFT_Z`` sigma_0. The pipeline's threshold is then ``T sqrt(1 + (q / qbar)^2)``
   (``methods.synthetic_angles``). A first version with one T per angle sized it on the
   calibration climbs' low speed: blind in cruise, short in a held-out climb.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy import optimize

from ..methods.synthetic_angles import MIN_QBAR, N_COEF, noise_moments, solve_models
from ..pipelines.airdata import AirdataParams
from . import Mapper
from .driver import record_log

MODELS = ("lift", "path", "side")
MARGIN = 1.25  # T above the largest fault-free deviation (as fit_thresholds' margin)
LIFT_Z = 4.0  # T_alpha at least this many RMS of the fault-free lift deviation (few samples pass the gate)
N_BINS = 48  # dynamic-pressure bins of the largest deviations, 12 % wide
BIN_EDGES = MIN_QBAR * 1.12 ** np.arange(N_BINS + 1)  # 50 Pa .. 11 kPa (the last bin takes all above)
MIN_SIGMA = 1e-4  # rad (0.006 deg, below the smoothed vane noise), floor of the fitted spread sigma_0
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
    noise = noise_moments(s["noise_x"][ok][good], X[0][:, 1])
    return {"xx": np.einsum("kni,knj->kij", X, X), "xy": np.einsum("kni,kn->ki", X, Y),
            "yy": np.einsum("kn,kn->k", Y, Y), "n": np.full(3, float(good.sum())),
            "noise": noise, "zx": X[0].T @ X[1], "zy": X[0].T @ Y[1],
            "lo": np.array([X[0][:, 1].min(), X[1][:, 1].min()]), "hi": np.array([X[0][:, 1].max(), X[1][:, 1].max()])}


def deviation_sums(log: Path, probe: Any) -> np.ndarray | None:
    """(2, 5 + N_BINS) for [lift, side] over the armed samples (the lift's where the flight path
    does not say the configuration changed): the sums n, sum w, sum w^2, sum d^2, sum w d^2 with
    w = 1 / qbar^2 (the spread's fit), then max |d| per dynamic-pressure bin."""
    got = _armed(log, probe, "d_lift")
    if got is None:
        return None
    s, ok = got
    # the lift's own deviations: not where the flight path says the configuration changed (flaps:
    # the baseline re-bases there and the gate blocks), everywhere else, whether the gate passed
    # or not (a gust on the flight path can open the gate at any of them)
    lift_ok = s["llr_path"][ok] >= -probe.pipelines["airdata"].synthetic_margin
    out = np.zeros((2, 5 + N_BINS))
    qbar = np.maximum(s["qbar"][ok], MIN_QBAR)
    for k, (d, sel) in enumerate(((s["d_lift"][ok], lift_ok), (s["d_side"][ok], np.ones_like(lift_ok)))):
        fin = sel & np.isfinite(d)
        d, q = np.abs(d[fin]), qbar[fin]
        w, d2 = 1.0 / (q * q), d * d
        out[k, :5] = [d.size, w.sum(), w @ w, d2.sum(), w @ d2]
        np.maximum.at(out[k, 5:], np.clip(np.searchsorted(BIN_EDGES, q) - 1, 0, N_BINS - 1), d)
    return out


def spread(sums: np.ndarray) -> tuple[float, float]:
    """(sigma_0, c) of sigma(qbar)^2 = sigma_0^2 + c^2 / qbar^2 by non-negative least squares of
    d^2 on [1, 1 / qbar^2] from ``deviation_sums``' first five sums."""
    n, sw, sww, sd, swd = sums[:5]
    normal = np.array([[n, sw], [sw, sww]]) + np.diag([1e-12, 1e-12 * sww])
    a = np.linalg.cholesky(normal).T  # a^T a = normal
    b = np.linalg.solve(a.T, np.array([sd, swd]))
    x = optimize.nnls(a, b)[0]
    return max(float(np.sqrt(x[0])), MIN_SIGMA), float(np.sqrt(x[1]))


def fit(logs: list[Path], probe: Any, params: AirdataParams, mapper: Mapper) -> tuple[dict[str, Any], list[str]]:
    """Profile values (``pipelines.airdata.synthetic_*``) and report lines (module docstring)."""
    base = probe.pipelines["airdata"]
    fitting = replace(probe, pipelines={**probe.pipelines, "airdata": replace(
        base, synthetic_angles=True, synthetic_coef=[], synthetic_envelope=[])})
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
    lo, hi = np.min([p["lo"] for p in parts], axis=0), np.max([p["hi"] for p in parts], axis=0)
    envelope = [float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])]
    lines.append(f"  synthetic envelope: -f_z / qbar {lo[0]:.4g}..{hi[0]:.4g} m^2/kg, flight-path alpha "
                 f"{np.degrees(lo[1]):.1f}..{np.degrees(hi[1]):.1f} deg (the quadratic terms' tangent outside)")
    judged = replace(probe, pipelines={**probe.pipelines, "airdata": replace(
        base, synthetic_angles=True, synthetic_coef=flat, synthetic_envelope=envelope, synthetic_threshold=[1e30, 1e30],
        synthetic_sigma_path=sigma_path)})
    devs = [x for x in mapper(deviation_sums, [(log, judged) for log in logs]) if x is not None]
    if not devs:
        raise ValueError("calibrate: no synthetic-angle deviations in flight (no vanes?)")
    d = np.sum(devs, axis=0)
    d[:, 5:] = np.max(devs, axis=0)[:, 5:]  # the sums add, the bins' maxima do not
    thresholds, knees = [], []
    for k, (name, floor) in enumerate((("alpha", LIFT_Z), ("beta", 0.0))):
        sigma0, c = spread(d[k])
        knee = c / sigma0
        # the largest fault-free |d| / sigma(qbar) (each bin at its upper edge: its smallest sigma)
        z = np.max(d[k, 5:] / (sigma0 * np.hypot(1.0, knee / BIN_EDGES[1:])))
        z = max(MARGIN * float(z), floor)
        thresholds.append(z * sigma0)
        knees.append(knee)
        lines.append(f"  synthetic {name} threshold ({n} samples): {np.degrees(thresholds[-1]):.2f} deg x sqrt(1 + "
                     f"({knee:.0f} Pa / qbar)^2) = {z:.1f} x the fault-free spread sigma_0 "
                     f"{np.degrees(sigma0):.2f} deg "
                     f"(with the force part {c:.3g} rad Pa / qbar); {MARGIN:g} x the largest deviation / spread"
                     + (f", at least {floor:g}; over the samples outside configuration changes" if floor else ""))
    lines.append(f"  synthetic flight-path spread {np.degrees(sigma_path):.2f} deg")
    values = {"pipelines.airdata.synthetic_coef": flat,
              "pipelines.airdata.synthetic_envelope": envelope,
              "pipelines.airdata.synthetic_threshold": thresholds,
              "pipelines.airdata.synthetic_knee": knees,
              "pipelines.airdata.synthetic_sigma_path": sigma_path}
    return values, lines
