"""Shared by the airdata tests and benchmarks: feed a simulated flight (the simulator's fast
numpy path, ``groundfdi.sim.airdata.sample``) straight into the ``airdata`` pipeline through a
``SignalState``, in the order the telemetry brings it (the IMU message of a tick first, then
attitude, vanes and airspeed), and score its verdicts against the injected faults.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from groundfdi.events import Verdict
from groundfdi.pipeline import pipeline_class
from groundfdi.signals import SignalState
from groundfdi.sim import airdata as sa

IMU = ("ax", "ay", "az", "gyro_x", "gyro_y", "gyro_z")
OUTPUTS = ("airspeed", "aoa", "ssa", "roll", "pitch", "yaw")
SUFFIX = {"airspeed": "V", "aoa": "alpha", "ssa": "beta"}


@dataclass
class Run:
    t: np.ndarray  # seconds since the flight's start
    series: dict[str, np.ndarray]
    verdicts: list[list[Verdict]]
    cpu_us_per_step: float
    pipeline: Any = None


def drive(flight: sa.Flight, params: Any, profile: Any, gaps: tuple[tuple[float, float], ...] = (),
          mute_outputs: tuple[tuple[float, float], ...] = ()) -> Run:
    """Step the pipeline on every IMU sample of ``flight``; ``gaps`` (t0, t1) drop all messages,
    ``mute_outputs`` (t0, t1) drop the air-data and attitude messages only."""
    P = pipeline_class("airdata")(params, profile)
    sig = SignalState()
    sigs = flight.signals()
    cols = {n: sigs[n].tolist() for n in IMU + OUTPUTS}
    tb = flight.boot_s.tolist()
    t_rel = flight.t.tolist()
    n = len(tb)
    rec: dict[str, list[float]] = {}
    verdicts: list[list[Verdict]] = []
    val, tim = sig.value, sig.time
    cpu = 0.0
    for k in range(n):
        if any(a <= t_rel[k] < b for a, b in gaps):
            verdicts.append([])
            for lst in rec.values():
                lst.append(math.nan)
            continue
        t = tb[k]
        for name in IMU:
            val[name] = cols[name][k]
            tim[name] = t
        c0 = time.process_time()
        vs = P.step(t, sig)
        cpu += time.process_time() - c0
        verdicts.append(vs)
        for key, v in P.series.items():
            lst = rec.get(key)
            if lst is None:
                lst = rec[key] = [math.nan] * k
            lst.append(v)
        for lst in rec.values():
            if len(lst) < k + 1:
                lst.append(math.nan)
        if any(a <= t_rel[k] < b for a, b in mute_outputs):
            continue
        for name in OUTPUTS:
            val[name] = cols[name][k]
            tim[name] = t
    return Run(np.asarray(t_rel), {k: np.asarray(v) for k, v in rec.items()}, verdicts,
               cpu / n * 1e6, P)


@dataclass
class FaultScore:
    sensor: str
    kind: str
    t_start: float
    t_end: float
    delay_s: float  # first detection D_i after t_start (nan: missed)
    kind_at_end: str  # characterisation 0.1 s before t_end
    est_err_mean: float  # mean of f_bar - f over the flagged samples of the window
    est_err_std: float
    est_rms_rel: float = math.nan


@dataclass
class Score:
    faults: list[FaultScore] = field(default_factory=list)
    false_seconds: dict[str, float] = field(default_factory=dict)  # D_i outside windows (+grace)


def score(run: Run, flight: sa.Flight, grace_s: float = 1.0) -> Score:
    """Detection delay, isolation and estimate errors per injected fault; detection time of each
    sensor outside its fault windows (a window counts until t_end + ``grace_s``)."""
    t = run.t
    dt = float(np.median(np.diff(t)))
    out = Score()
    for sensor, suf in SUFFIX.items():
        D = np.nan_to_num(run.series.get("D_" + suf, np.zeros_like(t))) > 0
        inside = np.zeros_like(t, dtype=bool)
        for f in flight.params.faults:
            if f.sensor != sensor:
                continue
            t1 = f.t_end if f.t_end is not None else t[-1]
            w = (t >= f.t_start) & (t < t1)
            inside |= (t >= f.t_start) & (t < t1 + grace_s)
            hit = np.flatnonzero(w & D)
            delay = float(t[hit[0]] - f.t_start) if hit.size else math.nan
            k_end = int(np.searchsorted(t, t1 - 0.1))
            kind = ""
            for v in run.verdicts[k_end] if k_end < len(run.verdicts) else []:
                if v.sensor == sensor and v.active:
                    kind = v.estimate.get("kind", "")
            i = list(SUFFIX).index(sensor)
            flagged = w & (np.nan_to_num(run.series["FA_" + suf]) > 0)
            err = run.series["f_" + suf][flagged] - flight.f[flagged, i]
            out.faults.append(FaultScore(
                sensor, f.kind, f.t_start, t1, delay, kind,
                float(err.mean()) if err.size else math.nan,
                float(err.std()) if err.size else math.nan))
        out.false_seconds[sensor] = float((D & ~inside).sum() * dt)
    return out
