"""Calibration of the ``airspeed`` pipeline (``groundfdi calibrate --pipeline airspeed``).

Fits the AR whitening filters, initial parameters, Weibull thresholds (43)-(44), weather law,
level envelopes, parameter guards, GPS check threshold and reset ellipse (48) on fault-free
flights and writes them into a profile copy.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import RHO0, isa_density, tas_from_ias
from ..pipelines.airspeed import AirspeedParams, AirspeedPipeline
from . import register, serial_map
from .airspeed_fits import CALIBRATED_KEYS, CalibrationResult, Flight, calibrate_runs, open_loop_params
from .driver import SignalStream, record_log, run_stream
from .pooled import Corpus
from .propeller import propeller_check, shaft_speed_response

__all__ = ["CALIBRATED_KEYS", "CalibrationResult", "calibrate", "calibrate_streams", "log_series", "open_loop_params"]


_CAL_SERIES = ("r1", "r2", "r3", "glrt_r1", "glrt_r2", "glrt_r3", "a_hat", "theta_uu", "turbulence", "armed",
               "level_r1", "level_r2", "level_r3", "armed_r1",
               "level_start", "level_r5", "gps_incons", "alpha", "cx_imu", "response_g", "triangle_lo")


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


def calibrate_streams(streams: list[SignalStream], profile: Any, pfa_per_hour: float,
                      params: AirspeedParams | None = None) -> CalibrationResult:
    """``calibrate_runs`` on signal streams (the benchmarks' simulated flights, without MAVLink)."""
    base: AirspeedParams = params if params is not None else profile.pipelines["airspeed"]
    ias = profile.telemetry.airspeed_kind == "IAS"

    fs = profile.airframe.in_flight_speed

    def run(prm: AirspeedParams, first: bool) -> list[Flight]:
        return [(run_stream(AirspeedPipeline(prm, profile), st, _CAL_SERIES), [_flight_scale(st, ias)] if first
                 else [], [shaft_speed_response(st, fs)[0]] if first else []) for st in streams]

    return calibrate_runs(serial_map, run, base, pfa_per_hour)


def log_series(log: Path, profile: Any, prm: AirspeedParams, with_scale: bool) -> Flight:
    """One log's part of a calibration pass: the airspeed pipeline's series the fits read (``t``
    and ``_CAL_SERIES``) replayed with ``prm``, and with ``with_scale`` the pitot scale of each of
    its boots (``_flight_scale``) and how its engine speed follows the throttle
    (``shaft_speed_response``)."""
    prof = replace(profile, run=["airspeed"], pipelines={**profile.pipelines, "airspeed": prm})
    rec = record_log(log, prof, FLIGHT_SCALE_SIGNALS if with_scale else ())
    s = rec.series["airspeed"]
    ias = profile.telemetry.airspeed_kind == "IAS"
    scales = [_flight_scale(st, ias) for st in rec.signals] if with_scale else []
    slopes = ([shaft_speed_response(st, profile.airframe.in_flight_speed)[0] for st in rec.signals]
              if with_scale else [])
    return {k: s[k] for k in ("t", *_CAL_SERIES) if k in s}, scales, slopes


@register("airspeed")
def calibrate(logs: list[Path], profile_path: Path, out_path: Path, pfa_per_hour: float,
              mapper: Corpus = serial_map) -> str:
    """Fit the airspeed pipeline on fault-free ``logs`` and write a calibrated copy of the profile.

    The whitening filters, the initial pitot scale and drag parameter, the Weibull
    thresholds (44) (with the weather law), and the reset ellipse (48) are fitted;
    every other line of the profile, comments included, is kept. Returns the report.
    Each pass keeps ``log_series`` of every log with ``mapper`` (this process, or the Dask
    workers); ``calibrate_runs`` pools fixed-size summaries of them.
    """
    from ..profile import load_profile
    from ..profile.edit import set_values

    profile = load_profile(profile_path)
    if "airspeed" not in profile.pipelines:
        raise ValueError(f"{profile_path}: the profile does not run the airspeed pipeline")
    if len(logs) < MIN_LOGS:
        raise ValueError(f"calibrate --pipeline airspeed needs at least {MIN_LOGS} fault-free logs, got {len(logs)}: "
                         "the level envelope m0 + m1 s is fitted through one maximum per flight")

    def run(prm: AirspeedParams, first: bool) -> list[Any]:
        return mapper.keep(log_series, [(log, profile, prm, first) for log in logs])

    res = calibrate_runs(mapper, run, profile.pipelines["airspeed"], pfa_per_hour)
    seen, line = propeller_check(res.shaft_slopes, profile.airframe.propeller)
    values = dict(res.values)
    if seen is not None:
        values["airframe.propeller"] = seen
    set_values(profile_path, out_path, values, note=f"calibrated on {len(logs)} logs")
    load_profile(out_path)  # the written profile must load (and pass the gain bound)
    return res.report + "\n" + line
