"""``ResponseCheck``: does the pitot follow the aircraft's own accelerations (methods/pitot_response.py)?

A frozen reading (noise still on it) and a pneumatic lag both leave R1 and R2 near zero while the
aircraft holds its speed: the pitot is wrong only once the speed moves, and then only by what it
missed. The IMU sees every move; this check turns the pitot's failure to follow it into
``z = g / response_threshold`` (>= 1: the pitot's signature; propulsion and GPS faults move the
aircraft and the pitot together, and do not move g), with the best lag and its variance.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ...methods.pitot_response import PitotResponse, airpath_acceleration
from ...methods.synthetic_angles import flight_path_alpha
from ...signals import SignalState
from .params import AirspeedParams


class ResponseState(NamedTuple):
    z: float  # g / threshold (0 while the test is off or its window not full)
    g: float  # the GLR statistic (nan: not known)
    tau: float  # the best lag [s] (inf frozen)
    tau_var: float  # its variance [s^2]


OFF = ResponseState(0.0, math.nan, math.nan, math.nan)


class ResponseCheck:
    """Feeds ``PitotResponse`` with the pitot's TAS and the air-path acceleration while the IMU
    and attitude are fresh; any stale input or gap restarts its window."""

    def __init__(self, p: AirspeedParams) -> None:
        self.p = p
        self.on = p.response_check
        self.test = PitotResponse(p.response_bin_s, p.response_window, p.response_taus)
        self.state = OFF

    def reset(self) -> None:
        self.test.reset()
        self.state = OFF

    def update(self, t: float, dt: float, v_pitot: float, vg: float, sig: SignalState) -> ResponseState:
        if not self.on:
            return OFF
        p = self.p
        val, tr = sig.value, sig.time
        fresh = all(k in val and t - tr[k] <= p.imu_max_age_s for k in ("ax", "az"))
        if not fresh:
            self.reset()
            return OFF
        pitch, roll = val["pitch"], val.get("roll", 0.0)
        alpha = 0.0
        if "vd" in val and t - tr["vd"] <= p.gps_max_age_s:
            vd = val["vd"]
            alpha = float(flight_path_alpha(pitch, roll, 0.0, vd, math.hypot(vg, vd)))
        res = self.test.update(dt, v_pitot, airpath_acceleration(val["ax"], val["az"], pitch, roll, alpha))
        if res is not None:
            thr = p.response_threshold
            z = max(res.g, 0.0) / thr if thr > 0.0 and math.isfinite(thr) else 0.0
            self.state = ResponseState(z, res.g, res.tau, res.tau_var)
        return self.state
