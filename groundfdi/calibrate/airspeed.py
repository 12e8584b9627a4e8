"""Calibration of the ``airspeed`` pipeline (``groundfdi calibrate --pipeline airspeed``).

Fits the AR whitening filters, initial parameters, Weibull thresholds (43)-(44), weather law,
level envelopes, parameter guards, GPS check threshold and reset ellipse (48) on fault-free
flights and writes them into a profile copy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import RHO0, isa_density, tas_from_ias
from ..methods.glrt import fit_ar
from ..methods.level_test import envelope_law, extreme_k
from ..methods.reset_test import ls_line
from ..methods.weibull_threshold import (
    fit_weather_law,
    fit_weibull_tail,
    p_fa_per_decision,
    pooled_shape,
    threshold,
    weather_factor,
)
from ..pipelines.airspeed import RESIDUALS, AirspeedParams, AirspeedPipeline
from . import Mapper, register, serial_map
from .driver import SignalStream, record_log, run_stream
from .propeller import propeller_check, shaft_speed_response


def open_loop_params(p: AirspeedParams) -> AirspeedParams:
    """``p`` with every decision disabled: no freeze, no guards, no alarm (calibration runs)."""
    return replace(p, freeze_fraction=1.0, weibull_b=[1e12] * 3, threshold_mode="fixed", scale_guard=1e9,
                   theta_guard=1e9, level_test=False)


#: the parameters ``calibrate`` fits (and writes into a profile)
CALIBRATED_KEYS = ("scale0", "theta_uu0", "ar_r1", "ar_r2", "ar_r3", "pfa_per_hour", "weibull_k", "weibull_b",
                   "weather_ref", "weather_exponent", "reset_axis_r", "reset_axis_slope", "alarm_joint_level",
                   "scale_guard", "theta_guard", "gps_check_threshold", "level_k", "level_scale0", "level_scale1",
                   "level_start_scale0", "level_start_scale1")

#: fitted only for the two-parameter form (28) (``two_parameter``)
TWO_PARAMETER_KEYS = ("theta_uua0", "theta_uuaa0")

_CAL_SERIES = ("r1", "r2", "r3", "glrt_r1", "glrt_r2", "glrt_r3", "a_hat", "theta_uu", "turbulence", "armed",
               "level_r1", "level_r2", "level_r3", "armed_r1",
               "level_start", "level_r5", "gps_incons", "alpha", "cx_imu")


def _rolling_line(t: np.ndarray, r: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares slope (47) and end-of-window level over every window of n samples."""
    if t.size < n:
        return np.zeros(0), np.zeros(0)
    from numpy.lib.stride_tricks import sliding_window_view

    tw = sliding_window_view(t, n)
    return ls_line(tw - tw[:, -1:], sliding_window_view(r, n))


#: the raw signals the flight's pitot scale is fitted to, and the propeller check's
FLIGHT_SCALE_SIGNALS = ("airspeed", "vn", "ve", "alt", "engine_speed", "throttle", "groundspeed")
#: the level test's Gumbel fit takes one maximum per flight (normalised by the envelope m0 + m1 s through
#: them): one flight leaves a single value and nothing to fit
MIN_LOGS = 2


def _flight_scale(st: SignalStream, ias: bool, min_speed: float = 15.0) -> float:
    """Pitot scale a of (6) of one flight: robust least squares of a |v_g - w| = v_pitot over
    the whole flight with a constant wind w (soft-L1 loss for gusts); v_pitot the true airspeed
    (converted from IAS with the ISA density at the altitude when the source reports IAS)."""
    from scipy.optimize import least_squares

    t, names, idx, val = st
    if not {"airspeed", "vn", "ve"} <= set(names):
        return math.nan
    ti = {n: t[idx == names.index(n)] for n in ("airspeed", "vn", "ve")}
    vi = {n: val[idx == names.index(n)] for n in ("airspeed", "vn", "ve")}
    tg = ti["vn"]
    vp = np.interp(tg, ti["airspeed"], vi["airspeed"])
    if ias:
        rho = np.full(tg.size, RHO0)
        if "alt" in names:
            alt = np.interp(tg, t[idx == names.index("alt")], val[idx == names.index("alt")])
            rho = np.array([isa_density(h) for h in alt])
        vp = np.array([tas_from_ias(v, r) for v, r in zip(vp.tolist(), rho.tolist(), strict=True)])
    vn, ve = vi["vn"], np.interp(tg, ti["ve"], vi["ve"])
    ok = np.hypot(vn, ve) > min_speed
    if ok.sum() < 100:
        return math.nan
    vn, ve, vp = vn[ok], ve[ok], vp[ok]

    def res(z: np.ndarray) -> np.ndarray:
        return z[2] * np.hypot(vn - z[0], ve - z[1]) - vp

    sol = least_squares(res, [0.0, 0.0, 1.0], loss="soft_l1", f_scale=1.0)
    return float(sol.x[2])


def _two_parameter_fit(runs: list[dict[str, np.ndarray]], armed: list[np.ndarray],
                       quadratic: bool = True) -> tuple[float, float, float, str]:
    """(Theta_uu0, Theta_uua0, the alpha^2 coefficient, report line) of (28) from the IMU: robust least
    squares of the C_x the accelerometer sees, (ax - F_T/m) / F_1 at the pitot airspeed, on [1, alpha,
    alpha^2] (``quadratic``; else [1, alpha]) over every armed sample."""
    from scipy.optimize import least_squares

    cx = np.concatenate([r["cx_imu"][m] for r, m in zip(runs, armed, strict=True)])
    al = np.concatenate([r["alpha"][m] for r, m in zip(runs, armed, strict=True)])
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


def _block_means(x: np.ndarray, block: int) -> np.ndarray:
    n = x.size // block
    return x[: n * block].reshape(n, block).mean(axis=1)


@dataclass
class CalibrationResult:
    values: dict[str, Any]  # "pipelines.airspeed.KEY" -> value
    report: str
    per_flight: list[dict[str, Any]]


Runner = Callable[[AirspeedParams], list[dict[str, np.ndarray]]]


def calibrate_streams(streams: list[SignalStream], profile: Any, pfa_per_hour: float,
                      params: AirspeedParams | None = None) -> CalibrationResult:
    """``calibrate_runs`` on signal streams (the benchmarks' simulated flights, without MAVLink)."""
    base: AirspeedParams = params if params is not None else profile.pipelines["airspeed"]

    def run(prm: AirspeedParams) -> list[dict[str, np.ndarray]]:
        return [run_stream(AirspeedPipeline(prm, profile), st, _CAL_SERIES) for st in streams]

    ias = profile.telemetry.airspeed_kind == "IAS"
    return calibrate_runs(run, lambda: [_flight_scale(st, ias) for st in streams], base, pfa_per_hour)


def calibrate_runs(run: Runner, flight_scales: Callable[[], list[float]], base: AirspeedParams,
                   pfa_per_hour: float) -> CalibrationResult:
    """Fit initial parameters, whitening, Weibull thresholds, weather law and reset ellipse on
    fault-free flights. ``run(params)`` gives each flight's series with those parameters;
    ``flight_scales()`` each flight's pitot scale (after the first run)."""
    # pass 1: open-loop residuals and the adaptive parameters the flights settle on
    runs = run(open_loop_params(replace(base, ar_r1=[0.0], ar_r2=[0.0], ar_r3=[0.0])))
    armed = [r["armed"] > 0 for r in runs]
    per_window = base.window * base.block
    if not any(m.sum() > per_window * 10 for m in armed):
        raise ValueError("calibrate: no log has enough flight (ground speed above flight speed) to calibrate on")
    scale_f = [a for a in flight_scales() if math.isfinite(a)]
    theta_f = [float(np.median(r["theta_uu"][m][m.sum() // 2:])) for r, m in zip(runs, armed, strict=True)
               if m.any()]
    scale0, theta0 = float(np.median(scale_f)), float(np.median(theta_f))
    theta_a0, theta_aa0, drag_line = 0.0, 0.0, ""
    if base.two_parameter:  # (28): the drag parameters from the accelerometer, not the adapted Theta_uu
        theta0, theta_a0, theta_aa0, drag_line = _two_parameter_fit(runs, armed, quadratic=not base.theta_uua_adapt)
    ar = {}
    for k in ("r1", "r2", "r3"):
        blocks = [_block_means(r[k][m], base.block) for r, m in zip(runs, armed, strict=True)]
        phi = fit_ar(np.concatenate(blocks), base.ar_order)
        total = float(np.sum(phi))
        if total > base.ar_max_sum:
            phi = phi * (base.ar_max_sum / total)
        ar[k] = phi if phi.size else np.zeros(1)
    # pass 2: the GLRT statistics with whitening and calibrated starting parameters
    p2 = replace(base, scale0=scale0, theta_uu0=theta0, theta_uua0=theta_a0, theta_uuaa0=theta_aa0,
                 ar_r1=[float(x) for x in ar["r1"]],
                 ar_r2=[float(x) for x in ar["r2"]], ar_r3=[float(x) for x in ar["r3"]])
    runs = run(open_loop_params(p2))
    armed = [r["armed"] > 0 for r in runs]
    keep = [i for i, m in enumerate(armed) if m.sum() > per_window * 10]
    window_s = per_window * base.sample_interval_s
    p_fa = p_fa_per_decision(pfa_per_hour, window_s)
    per_flight: list[dict[str, Any]] = []
    for i in keep:
        r, m = runs[i], armed[i]
        row: dict[str, Any] = {"flight": i, "hours": float(m.sum() * base.sample_interval_s / 3600.0),
                               "turbulence": float(np.median(r["turbulence"][m]))}
        for k in ("r1", "r2", "r3"):
            x = r[f"glrt_{k}"][m]
            row[k] = fit_weibull_tail(x, base.tail_fraction, n_eff=x.size / per_window)
            row[f"max_{k}"] = float(x.max())
        per_flight.append(row)
    lines = [f"airspeed calibration on {len(keep)} flights, {sum(f['hours'] for f in per_flight):.2f} h "
             f"in flight; target {pfa_per_hour:g} false alarms/h/residual -> P_FA {p_fa:.3g} per "
             f"{window_s:g} s window (44)",
             f"initial parameters: scale0 a = {scale0:.4f} (flights {min(scale_f):.4f}..{max(scale_f):.4f}), "
             f"theta_uu0 = {theta0:.4f} (flights {min(theta_f):.4f}..{max(theta_f):.4f})",
             "AR pre-whitening: " + ", ".join(f"{k} [{', '.join(f'{c:.3f}' for c in ar[k])}]" for k in ar)]
    if drag_line:
        lines.insert(2, drag_line)
    ks, bs, kappas = [], [], []
    s_idx = [f["turbulence"] for f in per_flight]
    s_ref = float(np.median(s_idx))
    for k in ("r1", "r2", "r3"):
        fits = [f[k] for f in per_flight]
        x_all = [runs[i][f"glrt_{k}"][armed[i]] for i in keep]
        pooled = pooled_shape(x_all, [f.b for f in fits], base.tail_fraction,
                              n_eff=sum(x.size for x in x_all) / per_window)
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
        z_all = []
        for i in keep:
            r, m = runs[i], armed[i]
            s_f = np.asarray(r["turbulence"][m], dtype=float)
            z = np.full(s_f.size, np.inf)
            for k in base.alarm_residuals:
                j = RESIDUALS.index(k)
                g0 = threshold(bs[j], ks[j], p_fa)
                kap = kappas[j] if base.threshold_mode == "weather" else 0.0
                law = weather_factor(s_f, s_ref, kap, base.weather_ratio_lo, base.weather_ratio_hi)
                z = np.minimum(z, r[f"glrt_{k}"][m] / (g0 * law))
            z_all.append(z)
        z_pool = np.concatenate(z_all)
        jfit = fit_weibull_tail(z_pool, base.tail_fraction, n_eff=z_pool.size / per_window)
        # the point estimate of the tail is not enough here (it let fault-free held-out flights through):
        # the level is the extrapolation with the 99 % confidence bounds on the safe side (k low, b high)
        point = threshold(jfit.b, jfit.k, p_fa)
        fitted = min(1.0, threshold(jfit.b_ci[1], jfit.k_ci[0], p_fa))
        joint_level = fitted if base.alarm_joint_fit else 1.0
        lines.append(f"operator alarm ({'+'.join(base.alarm_residuals)}): min g_i/gamma_i tail k = {jfit.k:.3f} "
                     f"[{jfit.k_ci[0]:.3f}, {jfit.k_ci[1]:.3f}], b = {jfit.b:.4f} [{jfit.b_ci[0]:.4f}, "
                     f"{jfit.b_ci[1]:.4f}] (99 %), largest fault-free {float(z_pool.max()):.3f}; level {point:.3f} "
                     f"(point fit), {fitted:.4f} (99 % bounds) -> alarm_joint_level = {joint_level:g}")
    # level test: envelopes of the per-flight largest |level| against turbulence (start window and the
    # rest of the flight separately), and k from a Gumbel fit of the maxima over their envelope
    env: dict[str, list[list[float]]] = {"cruise": [[], []], "start": [[], []]}
    norm_max: list[np.ndarray] = []
    p_flight = []
    for k in (*RESIDUALS, "r5"):
        maxima = {}
        for phase in ("cruise", "start"):
            m_f, s_f = [], []
            for i in keep:
                r = runs[i]
                on = (r["armed"] if k in ("r2", "r5") else r["armed_r1"]) > 0
                st = r["level_start"] >= 2 if k in ("r2", "r5") else np.mod(r["level_start"], 2) >= 1
                on = on & (st if phase == "start" else ~st)
                if on.sum() == 0:
                    continue
                tb = np.clip(r["turbulence"][on], base.weather_ratio_lo * s_ref, base.weather_ratio_hi * s_ref)
                m_f.append(float(np.max(np.abs(r[f"level_{k}"][on]))))
                s_f.append(float(np.median(tb)))
                if phase == "cruise" and k == "r2":
                    p_flight.append(pfa_per_hour * float(np.nansum(r["armed"])) * base.sample_interval_s / 3600.0)
            maxima[phase] = (np.array(m_f), np.array(s_f))
            m0, m1 = envelope_law(*maxima[phase])
            env[phase][0].append(round(m0, 4))
            env[phase][1].append(round(m1, 4))
            norm_max.append(maxima[phase][0] / (m0 + m1 * maxima[phase][1]))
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
    dev_a = max(float(np.nanmax(np.abs(runs[i]["a_hat"][runs[i]["armed_r1"] > 0] - scale0))) for i in keep)
    dev_th = max(float(np.nanmax(np.abs(runs[i]["theta_uu"][armed[i]] - theta0))) for i in keep)
    scale_guard = round(base.guard_margin * dev_a, 4)
    theta_guard = round(base.guard_margin * dev_th, 4)
    lines.append(f"parameter guards: largest fault-free |a_hat - scale0| {dev_a:.4f}, |Theta_uu - theta_uu0| "
                 f"{dev_th:.4f} -> scale_guard {scale_guard}, theta_guard {theta_guard} ({base.guard_margin:g} x)")
    # GPS consistency check: 1.5 x the largest fault-free value, at least 0.5 m/s
    e_max = max((float(np.nanmax(runs[i]["gps_incons"][armed[i]])) for i in keep
                 if np.isfinite(runs[i]["gps_incons"][armed[i]]).any()), default=math.nan)
    gps_thr = round(max(1.5 * e_max, 0.5), 3) if math.isfinite(e_max) else base.gps_check_threshold
    lines.append(f"GPS consistency: largest fault-free |position - integrated velocity| / "
                 f"{base.gps_check_window_s:g} s = {e_max:.3f} m/s -> gps_check_threshold {gps_thr}")
    # reset ellipse (48): 1.5 x the 99.9 % quantile of fault-free |level| and |slope|
    ax_r, ax_s = [], []
    for k in ("r1", "r2"):
        lv, sl = [], []
        for i in keep:
            r, m = runs[i], armed[i]
            slope, level = _rolling_line(r["t"][m], r[k][m], base.reset_window)
            lv.append(np.abs(level))
            sl.append(np.abs(slope))
        ax_r.append(round(1.5 * float(np.quantile(np.concatenate(lv), 0.999)), 4))
        ax_s.append(round(1.5 * float(np.quantile(np.concatenate(sl), 0.999)), 4))
    lines.append(f"reset ellipse (48): R_t = {ax_r}, Rdot_t = {ax_s}")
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
    }
    if base.two_parameter:
        values[pre + "theta_uua0"] = round(theta_a0, 5)
        values[pre + "theta_uuaa0"] = round(theta_aa0, 5)
    assert {k.rsplit(".", 1)[1] for k in values} == set(CALIBRATED_KEYS) | (set(TWO_PARAMETER_KEYS)
                                                                          if base.two_parameter else set())
    return CalibrationResult(values, "\n".join(lines), per_flight)


def log_series(log: Path, profile: Any, prm: AirspeedParams, with_scale: bool) -> tuple[dict[str, np.ndarray],
                                                                                      list[float], list[float]]:
    """One log's part of a calibration pass: the airspeed pipeline's series the fits read (``t``
    and ``_CAL_SERIES``) replayed with ``prm``, and with ``with_scale`` the pitot scale of each of
    its boots (``_flight_scale``) and how its engine speed follows the throttle (``shaft_speed_response``)."""
    prof = replace(profile, run=["airspeed"], pipelines={**profile.pipelines, "airspeed": prm})
    rec = record_log(log, prof, FLIGHT_SCALE_SIGNALS if with_scale else ())
    s = rec.series["airspeed"]
    ias = profile.telemetry.airspeed_kind == "IAS"
    scales = [_flight_scale(st, ias) for st in rec.signals] if with_scale else []
    slopes = [shaft_speed_response(st, profile.airframe.in_flight_speed)[0] for st in rec.signals] if with_scale else []
    return {k: s[k] for k in ("t", *_CAL_SERIES) if k in s}, scales, slopes


@register("airspeed")
def calibrate(logs: list[Path], profile_path: Path, out_path: Path, pfa_per_hour: float,
              mapper: Mapper = serial_map) -> str:
    """Fit the airspeed pipeline on fault-free ``logs`` and write a calibrated copy of the profile.

    The whitening filters, the initial pitot scale and drag parameter, the Weibull
    thresholds (44) (with the weather law), and the reset ellipse (48) are fitted;
    every other line of the profile, comments included, is kept. Returns the report.
    Each pass maps ``log_series`` over the logs with ``mapper``; ``calibrate_runs`` pools.
    """
    from ..profile import load_profile
    from ..profile.edit import set_values

    profile = load_profile(profile_path)
    if "airspeed" not in profile.pipelines:
        raise ValueError(f"{profile_path}: the profile does not run the airspeed pipeline")
    if len(logs) < MIN_LOGS:
        raise ValueError(f"calibrate --pipeline airspeed needs at least {MIN_LOGS} fault-free logs, got {len(logs)}: "
                         "the level envelope m0 + m1 s is fitted through one maximum per flight")
    scales: list[float] = []
    slopes: list[float] = []
    first = [True]

    def run(prm: AirspeedParams) -> list[dict[str, np.ndarray]]:
        out = mapper(log_series, [(log, profile, prm, first[0]) for log in logs])
        if first[0]:
            scales.extend(a for _s, sc, _sl in out for a in sc)
            slopes.extend(x for _s, _sc, sl in out for x in sl)
            first[0] = False
        return [series for series, _sc, _sl in out]

    res = calibrate_runs(run, lambda: scales, profile.pipelines["airspeed"], pfa_per_hour)
    seen, line = propeller_check(slopes, profile.airframe.propeller)
    values = dict(res.values)
    if seen is not None:
        values["airframe.propeller"] = seen
    set_values(profile_path, out_path, values, note=f"calibrated on {len(logs)} logs")
    load_profile(out_path)  # the written profile must load (and pass the gain bound)
    return res.report + "\n" + line
