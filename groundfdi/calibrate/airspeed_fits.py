"""The airspeed calibration's fits on kept flights (``pooled.Corpus``): each flight's series stay
where they were computed (this process, or a Dask worker), the fits read fixed-size summaries of
them: per-flight scalars and tail fits, merged moments and ``LogSums``, exact pooled quantiles.

A kept flight is ``(series, pitot scales)``: the airspeed pipeline's series of ``_CAL_SERIES``
over one log (or one simulated flight) and, on the first pass, the pitot scale of each boot.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..methods.glrt import ar_from_autocovariance
from ..methods.level_test import envelope_law, extreme_k
from ..methods.reset_test import ls_line
from ..methods.weibull_threshold import (
    fit_weather_law,
    fit_weibull_tail,
    p_fa_per_decision,
    threshold,
    weather_factor,
)
from ..pipelines.airspeed import RESIDUALS, AirspeedParams
from .airspeed_pitot_only import response_threshold, triangle_threshold
from .pooled import Corpus, pooled_median, pooled_quantiles, pooled_span, pooled_weibull_tail

#: fitted only for the two-parameter form (28) (``two_parameter``)
TWO_PARAMETER_KEYS = ("theta_uua0", "theta_uuaa0")

#: the parameters ``calibrate`` fits (and writes into a profile)
CALIBRATED_KEYS = ("scale0", "theta_uu0", "ar_r1", "ar_r2", "ar_r3", "pfa_per_hour", "weibull_k", "weibull_b",
                   "weather_ref", "weather_exponent", "reset_axis_r", "reset_axis_slope", "alarm_joint_level",
                   "scale_guard", "theta_guard", "gps_check_threshold", "level_k", "level_scale0", "level_scale1",
                   "level_start_scale0", "level_start_scale1", "response_threshold",
                   "triangle_threshold")

Flight = tuple[dict[str, np.ndarray], list[float], list[float]]  # series, pitot scales, shaft-speed slopes
#: ``run(params, first)`` -> the flights replayed with ``params``, kept in the corpus (with their
#: pitot scales when ``first``)
Runner = Callable[[AirspeedParams, bool], list[Any]]


@dataclass
class CalibrationResult:
    values: dict[str, Any]  # "pipelines.airspeed.KEY" -> value
    report: str
    per_flight: list[dict[str, Any]]
    #: per boot, how the engine speed follows the throttle (calibrate.propeller's check)
    shaft_slopes: list[float] = field(default_factory=list)


def open_loop_params(p: AirspeedParams) -> AirspeedParams:
    """``p`` with every decision disabled: no freeze, no guards, no alarm (calibration runs)."""
    return replace(p, freeze_fraction=1.0, weibull_b=[1e12] * 3, threshold_mode="fixed", scale_guard=1e9,
                   theta_guard=1e9, level_test=False)


def _rolling_line(t: np.ndarray, r: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares slope (47) and end-of-window level over every window of n samples."""
    if t.size < n:
        return np.zeros(0), np.zeros(0)
    from numpy.lib.stride_tricks import sliding_window_view

    tw = sliding_window_view(t, n)
    return ls_line(tw - tw[:, -1:], sliding_window_view(r, n))


def _block_means(x: np.ndarray, block: int) -> np.ndarray:
    n = x.size // block
    return x[: n * block].reshape(n, block).mean(axis=1)


# --- one flight's summaries (run where the flight is kept) ---

def _armed(f: Flight) -> np.ndarray:
    return f[0]["armed"] > 0


def _first_pass(f: Flight) -> tuple[int, float | None, list[float], list[float]]:
    """(armed samples, the drag parameter the flight settles on, its pitot scales, its shaft-speed slopes)."""
    r, m = f[0], _armed(f)
    theta = float(np.median(r["theta_uu"][m][m.sum() // 2:])) if m.any() else None
    return int(m.sum()), theta, list(f[1]), list(f[2])


def _cx_alpha(f: Flight) -> tuple[np.ndarray, np.ndarray]:
    """The armed samples' C_x from the IMU and alpha (the two-parameter drag fit's input)."""
    m = _armed(f)
    return f[0]["cx_imu"][m], f[0]["alpha"][m]


def _two_parameter_fit(cx: np.ndarray, al: np.ndarray, quadratic: bool = True) -> tuple[float, float, float, str]:
    """(Theta_uu0, Theta_uua0, the alpha^2 coefficient, report line) of (28) from the IMU: robust least
    squares of the C_x the accelerometer sees, (ax - F_T/m) / F_1 at the pitot airspeed, on [1, alpha,
    alpha^2] (``quadratic``; else [1, alpha]) over every armed sample."""
    from scipy.optimize import least_squares

    ok = np.isfinite(cx) & np.isfinite(al)
    if ok.sum() < 1000:
        raise ValueError("calibrate: the two-parameter form (28) needs the IMU's ax in the logs "
                         f"({int(ok.sum())} samples with ax and an angle of attack)")
    cx, al = cx[ok], al[ok]
    q = 1.0 if quadratic else 0.0
    sol = least_squares(lambda z: z[0] + z[1] * al + q * z[2] * al * al - cx, [float(np.median(cx)), 0.0, 0.0],
                        loss="soft_l1", f_scale=float(np.std(cx)) or 1.0)
    c0, c1, c2 = float(sol.x[0]), float(sol.x[1]), float(sol.x[2]) * q
    rms0 = float(np.sqrt(np.mean((cx - np.median(cx)) ** 2)))
    rms1 = float(np.sqrt(np.mean((cx - c0 - c1 * al - c2 * al * al) ** 2)))
    line = (f"two-parameter drag (28) from the IMU: C_x = {c0:.4f} + {c1:.4f} alpha + {c2:.4f} alpha^2 over {cx.size} "
            f"samples, alpha {np.degrees(np.quantile(al, 0.01)):.1f}..{np.degrees(np.quantile(al, 0.99)):.1f} deg "
            f"(1-99 %); rms misfit {rms1:.4f} (one parameter: {rms0:.4f})")
    return c0, c1, c2, line


def _blocks(f: Flight, k: str, block: int) -> np.ndarray:
    x = _block_means(f[0][k][_armed(f)], block)
    return x[np.isfinite(x)]


def _abs_dev(f: Flight, k: str, block: int, med: float) -> np.ndarray:
    return np.abs(_blocks(f, k, block) - med)


def _lag_sums(f: Flight, k: str, block: int, med: float, mad: float,
              order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """sum x_i x_(i+j), j = 0..order, of the clipped block means x, their first and last ``order``."""
    x = np.clip(_blocks(f, k, block) - med, -5 * mad, 5 * mad)
    n = x.size
    sums = np.array([x[: n - j] @ x[j:] if j < n else 0.0 for j in range(order + 1)])
    return sums, x[:order], x[max(n - order, 0):], n


def _second_pass(f: Flight, tail: float, per_window: int) -> dict[str, Any]:
    """Armed samples, median turbulence and, per residual, the tail fit and largest statistic."""
    r, m = f[0], _armed(f)
    row: dict[str, Any] = {"armed": int(m.sum()), "turbulence": float(np.median(r["turbulence"][m])) if m.any()
                           else math.nan}
    if m.sum() <= per_window * 10:  # too short to be fitted on (left out of the calibration)
        return row
    for k in RESIDUALS:
        x = r[f"glrt_{k}"][m]
        row[k] = fit_weibull_tail(x, tail, n_eff=x.size / per_window)
        row[f"max_{k}"] = float(x.max())
    return row


def _normalised(f: Flight, k: str, b: float) -> np.ndarray:
    return f[0][f"glrt_{k}"][_armed(f)] / b


def _joint(f: Flight, base: AirspeedParams, bs: list[float], ks: list[float], kappas: list[float], s_ref: float,
           p_fa: float) -> np.ndarray:
    """min_i g_i / gamma_i(s) over the alarm residuals at every armed sample."""
    r, m = f[0], _armed(f)
    s_f = np.asarray(r["turbulence"][m], dtype=float)
    z = np.full(s_f.size, np.inf)
    for k in base.alarm_residuals:
        j = RESIDUALS.index(k)
        g0 = threshold(bs[j], ks[j], p_fa)
        kap = kappas[j] if base.threshold_mode == "weather" else 0.0
        law = weather_factor(s_f, s_ref, kap, base.weather_ratio_lo, base.weather_ratio_hi)
        z = np.minimum(z, r[f"glrt_{k}"][m] / (g0 * law))
    return z


def _joint_max(f: Flight, *args: Any) -> float:
    z = _joint(f, *args)
    return float(np.max(z)) if z.size else -math.inf


def _level(f: Flight, base: AirspeedParams, s_ref: float, pfa_per_hour: float) -> dict[Any, Any]:
    """Per (residual, phase) the largest |level| and the median clipped turbulence where the level
    test runs; the flight's expected false alarms at ``pfa_per_hour``."""
    r = f[0]
    out: dict[Any, Any] = {"p": None}
    for k in (*RESIDUALS, "r5"):
        for phase in ("cruise", "start"):
            on = (r["armed"] if k in ("r2", "r5") else r["armed_r1"]) > 0
            st = r["level_start"] >= 2 if k in ("r2", "r5") else np.mod(r["level_start"], 2) >= 1
            on = on & (st if phase == "start" else ~st)
            if on.sum() == 0:
                out[k, phase] = None
                continue
            tb = np.clip(r["turbulence"][on], base.weather_ratio_lo * s_ref, base.weather_ratio_hi * s_ref)
            out[k, phase] = (float(np.max(np.abs(r[f"level_{k}"][on]))), float(np.median(tb)))
            if phase == "cruise" and k == "r2":
                out["p"] = pfa_per_hour * float(np.nansum(r["armed"])) * base.sample_interval_s / 3600.0
    return out


def _extremes(f: Flight, scale0: float, theta0: float) -> tuple[float, float, float | None]:
    """Largest |a_hat - scale0|, |Theta_uu - theta0| and GPS inconsistency (None: none finite)."""
    r, m = f[0], _armed(f)
    dev_a = float(np.nanmax(np.abs(r["a_hat"][r["armed_r1"] > 0] - scale0)))
    dev_th = float(np.nanmax(np.abs(r["theta_uu"][m] - theta0)))
    g = r["gps_incons"][m]
    return dev_a, dev_th, float(np.nanmax(g)) if np.isfinite(g).any() else None


def _reset(f: Flight, k: str, which: int, window: int) -> np.ndarray:
    """|slope| (0) or |level| (1) of the rolling line of (47) over every window of the armed samples."""
    r, m = f[0], _armed(f)
    return np.abs(_rolling_line(r["t"][m], r[k][m], window)[which])


# --- the pooled fits ---

def pooled_ar(corpus: Corpus, kept: Sequence[Any], k: str, block: int, order: int) -> np.ndarray:
    """``glrt.fit_ar`` of the concatenated block means of every flight: the median and MAD exact
    over the pool, the autocovariances from per-flight lag sums and the products across the
    joins of consecutive flights (their first and last ``order`` values)."""
    n = pooled_span(corpus, kept, _blocks, (k, block))[0]
    if order == 0 or n <= 4 * order:
        return np.zeros(order)
    med = pooled_median(corpus, kept, _blocks, (k, block))
    mad = pooled_median(corpus, kept, _abs_dev, (k, block, med)) or 1.0
    acc = np.zeros(order + 1)
    tail = np.zeros(0)
    for sums, head, last, size in corpus.each(_lag_sums, kept, k, block, med, mad, order):
        acc += sums
        joined = np.concatenate([tail, head])
        for j in range(1, order + 1):
            a = np.arange(max(tail.size - j, 0), tail.size)
            a = a[a + j < joined.size]
            acc[j] += float(joined[a] @ joined[a + j])
        tail = (last if size >= order else np.concatenate([tail, head]))[-order:]
    return ar_from_autocovariance(acc / n, order)


def calibrate_runs(corpus: Corpus, run: Runner, base: AirspeedParams, pfa_per_hour: float) -> CalibrationResult:
    """Fit initial parameters, whitening, Weibull thresholds, weather law and reset ellipse on
    fault-free flights. ``run(params, first)`` keeps each flight's series with those parameters
    in ``corpus`` (the pitot scales too when ``first``)."""
    # pass 1: open-loop residuals and the adaptive parameters the flights settle on
    kept = run(open_loop_params(replace(base, ar_r1=[0.0], ar_r2=[0.0], ar_r3=[0.0])), True)
    per_window = base.window * base.block
    try:
        first = list(corpus.each(_first_pass, kept))
        if not any(n > per_window * 10 for n, _t, _s, _sl in first):
            raise ValueError("calibrate: no log has enough flight (ground speed above flight speed) to calibrate on")
        scale_f = [a for _n, _t, sc, _sl in first for a in sc if math.isfinite(a)]
        theta_f = [t for _n, t, _s, _sl in first if t is not None]
        slopes = [x for _n, _t, _s, sl in first for x in sl]
        scale0, theta0 = float(np.median(scale_f)), float(np.median(theta_f))
        drag: tuple[float, float, str] = (0.0, 0.0, "")
        if base.two_parameter:  # (28): the drag parameters from the accelerometer, not the adapted Theta_uu
            # the robust fit takes every armed sample: brought here (the one fit not from fixed-size sums)
            pairs = list(corpus.each(_cx_alpha, kept))
            theta0, ta, taa, line = _two_parameter_fit(np.concatenate([c for c, _a in pairs]),
                                                       np.concatenate([a for _c, a in pairs]),
                                                       quadratic=not base.theta_uua_adapt)
            drag = (ta, taa, line)
        ar = {}
        for k in ("r1", "r2", "r3"):
            phi = pooled_ar(corpus, kept, k, base.block, base.ar_order)
            total = float(np.sum(phi))
            if total > base.ar_max_sum:
                phi = phi * (base.ar_max_sum / total)
            ar[k] = phi if phi.size else np.zeros(1)
    finally:
        corpus.drop(kept)
    # pass 2: the GLRT statistics with whitening and calibrated starting parameters
    p2 = replace(base, scale0=scale0, theta_uu0=theta0, theta_uua0=drag[0], theta_uuaa0=drag[1],
                 ar_r1=[float(x) for x in ar["r1"]],
                 ar_r2=[float(x) for x in ar["r2"]], ar_r3=[float(x) for x in ar["r3"]])
    every = run(open_loop_params(p2), False)
    try:
        res = _second_pass_fits(corpus, every, base, pfa_per_hour, scale0, theta0, scale_f, theta_f, ar, drag)
    finally:
        corpus.drop(every)
    res.shaft_slopes = slopes
    return res


def _second_pass_fits(corpus: Corpus, every: list[Any], base: AirspeedParams, pfa_per_hour: float, scale0: float,
                      theta0: float, scale_f: list[float], theta_f: list[float],
                      ar: dict[str, np.ndarray], drag: tuple[float, float, str]) -> CalibrationResult:
    per_window = base.window * base.block
    rows = list(corpus.each(_second_pass, every, base.tail_fraction, per_window))
    keep = [i for i, row in enumerate(rows) if row["armed"] > per_window * 10]
    kept = [every[i] for i in keep]
    window_s = per_window * base.sample_interval_s
    p_fa = p_fa_per_decision(pfa_per_hour, window_s)
    per_flight: list[dict[str, Any]] = []
    for i in keep:
        row = rows[i]
        per_flight.append({"flight": i, "hours": float(row["armed"] * base.sample_interval_s / 3600.0),
                           "turbulence": row["turbulence"],
                           **{k: row[k] for k in RESIDUALS}, **{f"max_{k}": row[f"max_{k}"] for k in RESIDUALS}})
    n_armed = sum(rows[i]["armed"] for i in keep)
    lines = [f"airspeed calibration on {len(keep)} flights, {sum(f['hours'] for f in per_flight):.2f} h "
             f"in flight; target {pfa_per_hour:g} false alarms/h/residual -> P_FA {p_fa:.3g} per "
             f"{window_s:g} s window (44)",
             f"initial parameters: scale0 a = {scale0:.4f} (flights {min(scale_f):.4f}..{max(scale_f):.4f}), "
             f"theta_uu0 = {theta0:.4f} (flights {min(theta_f):.4f}..{max(theta_f):.4f})",
             "AR pre-whitening: " + ", ".join(f"{k} [{', '.join(f'{c:.3f}' for c in ar[k])}]" for k in ar)]
    if drag[2]:
        lines.insert(2, drag[2])
    ks, bs, kappas = [], [], []
    s_idx = [f["turbulence"] for f in per_flight]
    s_ref = float(np.median(s_idx))
    for k in ("r1", "r2", "r3"):
        fits = [f[k] for f in per_flight]
        # the pooled shape: every flight's statistics over its own scale b_w (Fig. 10), tail-fitted together
        pooled = pooled_weibull_tail(corpus, kept, _normalised, (k,), base.tail_fraction,
                                     n_eff=n_armed / per_window, per_log=[(f.b,) for f in fits])
        b_ref, s_ref, kappa = fit_weather_law([f.b for f in fits], s_idx)
        b_fixed = max(f.b for f in fits)
        b_hi = max(f.b_ci[1] for f in fits)
        ks.append(round(pooled.k, 4))
        bs.append(round(b_fixed if base.threshold_mode == "fixed" else b_ref, 4))
        kappas.append(round(kappa, 4))
        lines.append(
            f"{k.upper()}: pooled shape k_w = {pooled.k:.3f} [{pooled.k_ci[0]:.3f}, {pooled.k_ci[1]:.3f}] (99 %), "
            f"per-flight b_w {min(f.b for f in fits):.3f}..{b_fixed:.3f} (upper 99 % bound {b_hi:.3f}); "
            f"weather law b_w = {b_ref:.3f} (s/{s_ref:.3f})^{kappa:.2f}; "
            f"fixed gamma = {threshold(b_fixed, pooled.k, p_fa):.2f}, at s_ref gamma = "
            f"{threshold(b_ref, pooled.k, p_fa):.2f}; largest fault-free statistic "
            f"{max(f[f'max_{k}'] for f in per_flight):.2f}")
    # joint operator-alarm level: the tail of min_i g_i / gamma_i(s) over the alarm residuals, pooled over
    # the flights (each ratio already carries the per-flight weather scaling of the threshold)
    joint_level = 1.0
    if base.alarm_rule == "all":
        args = (base, bs, ks, kappas, s_ref, p_fa)
        jfit = pooled_weibull_tail(corpus, kept, _joint, args, base.tail_fraction, n_eff=n_armed / per_window)
        z_max = float(np.max(np.array(list(corpus.each(_joint_max, kept, *args)))))
        # the point estimate of the tail is not enough here (it let fault-free held-out flights through):
        # the level is the extrapolation with the 99 % confidence bounds on the safe side (k low, b high)
        point = threshold(jfit.b, jfit.k, p_fa)
        fitted = min(1.0, threshold(jfit.b_ci[1], jfit.k_ci[0], p_fa))
        joint_level = fitted if base.alarm_joint_fit else 1.0
        lines.append(f"operator alarm ({'+'.join(base.alarm_residuals)}): min g_i/gamma_i tail k = {jfit.k:.3f} "
                     f"[{jfit.k_ci[0]:.3f}, {jfit.k_ci[1]:.3f}], b = {jfit.b:.4f} [{jfit.b_ci[0]:.4f}, "
                     f"{jfit.b_ci[1]:.4f}] (99 %), largest fault-free {z_max:.3f}; level {point:.3f} "
                     f"(point fit), {fitted:.4f} (99 % bounds) -> alarm_joint_level = {joint_level:g}")
    # level test: envelopes of the per-flight largest |level| against turbulence (start window and the
    # rest of the flight separately), and k from a Gumbel fit of the maxima over their envelope
    levels = list(corpus.each(_level, kept, base, s_ref, pfa_per_hour))
    env: dict[str, list[list[float]]] = {"cruise": [[], []], "start": [[], []]}
    norm_max: list[np.ndarray] = []
    p_flight = [lv["p"] for lv in levels if lv["p"] is not None]
    for k in (*RESIDUALS, "r5"):
        for phase in ("cruise", "start"):
            got = [lv[k, phase] for lv in levels if lv[k, phase] is not None]
            m_f, s_f = np.array([g[0] for g in got]), np.array([g[1] for g in got])
            m0, m1 = envelope_law(m_f, s_f)
            env[phase][0].append(round(m0, 4))
            env[phase][1].append(round(m1, 4))
            norm_max.append(m_f / (m0 + m1 * s_f))
    p1 = float(np.median(p_flight))
    level_k, q_gumbel = extreme_k(np.concatenate(norm_max), p1, base.level_margin)
    level_k = round(level_k, 3)
    lines.append(f"level test (tau {base.level_tau_s:g} s): envelope of the per-flight largest |level| "
                 f"m(s) = m0 + m1 s (R1, R2, R3, R5): first {base.level_start_s:g} s m0 = {env['start'][0]} m/s, "
                 f"m1 = {env['start'][1]} s; after m0 = {env['cruise'][0]}, m1 = {env['cruise'][1]}; Gumbel "
                 f"quantile of the normalised maxima for {p1:.2g} per flight {q_gumbel:.3f}; "
                 f"level_k = max(that, {base.level_margin:g}) = {level_k}")
    # parameter guards: how far the adapted a_hat and Theta_uu of fault-free flights (other airframes of the
    # type, other pitot installations) wander from the calibrated starting values, with a margin
    ext = list(corpus.each(_extremes, kept, scale0, theta0))
    dev_a, dev_th = max(e[0] for e in ext), max(e[1] for e in ext)
    scale_guard = round(base.guard_margin * dev_a, 4)
    theta_guard = round(base.guard_margin * dev_th, 4)
    lines.append(f"parameter guards: largest fault-free |a_hat - scale0| {dev_a:.4f}, |Theta_uu - theta_uu0| "
                 f"{dev_th:.4f} -> scale_guard {scale_guard}, theta_guard {theta_guard} ({base.guard_margin:g} x)")
    # GPS consistency check: 1.5 x the largest fault-free value, at least 0.5 m/s
    e_max = max((e[2] for e in ext if e[2] is not None), default=math.nan)
    gps_thr = round(max(1.5 * e_max, 0.5), 3) if math.isfinite(e_max) else base.gps_check_threshold
    lines.append(f"GPS consistency: largest fault-free |position - integrated velocity| / "
                 f"{base.gps_check_window_s:g} s = {e_max:.3f} m/s -> gps_check_threshold {gps_thr}")
    # reset ellipse (48): 1.5 x the 99.9 % quantile of fault-free |level| and |slope| (exact over the pool)
    ax_r, ax_s = [], []
    for k in ("r1", "r2"):
        q_level = pooled_quantiles(corpus, kept, _reset, (k, 1, base.reset_window), [0.999])[0]
        q_slope = pooled_quantiles(corpus, kept, _reset, (k, 0, base.reset_window), [0.999])[0]
        ax_r.append(round(1.5 * q_level, 4))
        ax_s.append(round(1.5 * q_slope, 4))
    lines.append(f"reset ellipse (48): R_t = {ax_r}, Rdot_t = {ax_s}")
    resp_thr, line = response_threshold(corpus, kept, base)
    tri_thr, line2 = triangle_threshold(corpus, kept, base)
    lines += [line, line2]
    pre = "pipelines.airspeed."
    values: dict[str, Any] = {
        pre + "scale0": round(scale0, 5), pre + "theta_uu0": round(theta0, 5),
        pre + "ar_r1": [round(float(c), 5) for c in ar["r1"]], pre + "ar_r2": [round(float(c), 5) for c in ar["r2"]],
        pre + "ar_r3": [round(float(c), 5) for c in ar["r3"]],
        pre + "pfa_per_hour": pfa_per_hour, pre + "weibull_k": ks, pre + "weibull_b": bs,
        pre + "weather_ref": round(s_ref, 5), pre + "weather_exponent": kappas,
        pre + "reset_axis_r": ax_r, pre + "reset_axis_slope": ax_s,
        pre + "alarm_joint_level": round(joint_level, 4),
        pre + "scale_guard": scale_guard, pre + "theta_guard": theta_guard, pre + "gps_check_threshold": gps_thr,
        pre + "level_k": level_k, pre + "level_scale0": env["cruise"][0], pre + "level_scale1": env["cruise"][1],
        pre + "level_start_scale0": env["start"][0], pre + "level_start_scale1": env["start"][1],
        pre + "response_threshold": resp_thr, pre + "triangle_threshold": tri_thr,
    }
    if base.two_parameter:
        values[pre + "theta_uua0"] = round(drag[0], 5)
        values[pre + "theta_uuaa0"] = round(drag[1], 5)
    assert {k.rsplit(".", 1)[1] for k in values} == set(CALIBRATED_KEYS) | (set(TWO_PARAMETER_KEYS)
                                                                          if base.two_parameter else set())
    return CalibrationResult(values, "\n".join(lines), per_flight)
