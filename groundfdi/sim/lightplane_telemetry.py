"""Sensor noise, GPS faults and MAVLink packing of the light-aircraft simulator
(``lightplane``): the sampled true values in, the telemetry contract's messages out."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..telemetry.encode import MavEmitter
from . import T0_UNIX

if TYPE_CHECKING:
    from .lightplane import Flight, FlightRecord

TWO_PI = 2.0 * math.pi

#: fields of the sampled true values per stream (the simulator records them in this order)
STREAM_FIELDS = {
    "vfr_hud": ("t", "airspeed", "groundspeed", "heading", "throttle", "alt", "climb"),
    "attitude": ("t", "roll", "pitch", "yaw", "p", "q", "r"),
    "highres_imu": ("t", "ax", "ay", "az", "p", "q", "r", "press_abs"),
    "gps": ("t", "pn", "pe", "alt", "vn", "ve", "vd"),
    "rpm": ("t", "engine_speed"),
    "heartbeat": ("t",),
    "aoa_ssa": ("t", "aoa", "ssa"),  # only with Flight.vanes (lightplane_vanes; noise added there)
}


def _gm(rng: np.random.Generator, n: int, sigma: float, tau: float, dt: float) -> np.ndarray:
    """First-order Gauss-Markov sequence (std ``sigma``, correlation time ``tau``)."""
    phi = math.exp(-dt / tau)
    e = rng.standard_normal(n) * sigma * math.sqrt(1 - phi * phi)
    out = np.empty(n)
    x = rng.standard_normal() * sigma
    for i in range(n):
        x = phi * x + e[i]
        out[i] = x
    return out


def sensor_streams(fl: Flight, rec: dict[str, list[tuple[float, ...]]],
             rng: np.random.Generator, rng_gps: np.random.Generator) -> dict[str, dict[str, np.ndarray]]:
    """Noise on the sampled values; GPS faults (docs/sim-lightplane.md has the noise figures)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, fields in STREAM_FIELDS.items():
        a = np.array(rec[name], dtype=float).reshape(-1, len(fields))
        out[name] = {f: a[:, i] for i, f in enumerate(fields)}
    v = out["vfr_hud"]
    nv = v["t"].size
    v["alt"] = v["alt"] + 0.3 * rng.standard_normal(nv)
    v["climb"] = v["climb"] + 0.15 * rng.standard_normal(nv)
    a = out["attitude"]
    na = a["t"].size
    for k in ("roll", "pitch"):
        a[k] = a[k] + math.radians(0.3) * rng.standard_normal(na)
    for k in ("p", "q", "r"):
        a[k] = a[k] + 0.004 * rng.standard_normal(na)
    m = out["highres_imu"]
    for k in ("ax", "ay", "az"):  # engine vibration after the onboard filter, per-flight bias
        m[k] = m[k] + 0.25 * rng.standard_normal(na) + 0.06 * rng.standard_normal()
    for k in ("p", "q", "r"):
        m[k] = m[k] + 0.006 * rng.standard_normal(na)
    m["press_abs"] = m["press_abs"] + 3.0 * rng.standard_normal(na)
    r = out["rpm"]
    r["engine_speed"] = r["engine_speed"] + (8.0 / 60.0) * rng.standard_normal(r["t"].size)
    g = out["gps"]
    ng, dtg = g["t"].size, 0.2
    for k in ("vn", "ve", "vd"):
        g[k] = g[k] + 0.06 * rng_gps.standard_normal(ng) + _gm(rng_gps, ng, 0.05, 5.0, dtg)
    g["pn"] = g["pn"] + _gm(rng_gps, ng, 1.5, 30.0, dtg)
    g["pe"] = g["pe"] + _gm(rng_gps, ng, 1.5, 30.0, dtg)
    g["alt"] = g["alt"] + _gm(rng_gps, ng, 2.5, 30.0, dtg)
    for f in fl.faults:
        on = (g["t"] >= f.t_start) & (g["t"] < (f.t_end if f.t_end is not None else np.inf))
        if f.kind == "gps_velocity_offset":  # a fixed horizontal direction (wind direction + 1 rad)
            c = math.atan2(math.sin(fl.wind_dir_to + 1.0), math.cos(fl.wind_dir_to + 1.0))
            g["vn"] = g["vn"] + on * f.magnitude * math.cos(c)
            g["ve"] = g["ve"] + on * f.magnitude * math.sin(c)
        elif f.kind == "gps_position_jump":
            g["pn"] = g["pn"] + on * f.magnitude * math.cos(0.7)
            g["pe"] = g["pe"] + on * f.magnitude * math.sin(0.7)
    lat0 = math.radians(fl.home_lat)
    g["lat"] = fl.home_lat + g["pn"] / 111_132.0
    g["lon"] = fl.home_lon + g["pe"] / (111_320.0 * math.cos(lat0))
    g["groundspeed"] = np.hypot(g["vn"], g["ve"])
    g["course"] = np.arctan2(g["ve"], g["vn"]) % TWO_PI
    v["groundspeed"] = np.interp(v["t"], g["t"], g["groundspeed"])
    return out


# ----------------------------------------------------------------------------- MAVLink
_ORDER = (("heartbeat", 0.0), ("gps", 0.001), ("highres_imu", 0.004), ("attitude", 0.005),
          ("aoa_ssa", 0.0055), ("rpm", 0.006), ("vfr_hud", 0.007))


def emit(rec: FlightRecord, em: MavEmitter) -> None:
    """Pack every sample in record order (HEARTBEAT, GPS, IMU, ATTITUDE, RPM, VFR_HUD last)."""
    s, fl = rec.streams, rec.flight
    ts, kinds, idx = [], [], []
    for j, (name, lat) in enumerate(_ORDER):
        t = s[name]["t"]
        ts.append(t + lat)
        kinds.append(np.full(t.size, j))
        idx.append(np.arange(t.size))
    t_all, k_all, i_all = np.concatenate(ts), np.concatenate(kinds), np.concatenate(idx)
    off, h0 = fl.boot_offset_s, fl.field_elevation_m
    for jj in np.lexsort((k_all, t_all)).tolist():
        name = _ORDER[int(k_all[jj])][0]
        i = int(i_all[jj])
        tu = T0_UNIX + float(t_all[jj])
        d = {k: float(v[i]) for k, v in s[name].items()}
        tb = d["t"] + off
        if name == "heartbeat":
            em.heartbeat(tu)
        elif name == "gps":
            em.gps_raw_int(tu, tb, d["lat"], d["lon"], d["alt"], d["groundspeed"], d["course"])
            em.global_position_int(tu + 0.001, tb, d["lat"], d["lon"], d["alt"], d["alt"] - h0, d["vn"],
                                   d["ve"], d["vd"], d["course"])
        elif name == "highres_imu":
            em.highres_imu(tu, tb, d["ax"], d["ay"], d["az"], d["p"], d["q"], d["r"], d["press_abs"])
        elif name == "attitude":
            em.attitude(tu, tb, d["roll"], d["pitch"], d["yaw"], d["p"], d["q"], d["r"])
        elif name == "aoa_ssa":
            em.aoa_ssa(tu, tb, d["aoa"], d["ssa"])
        elif name == "rpm":
            em.rpm(tu, d["engine_speed"])
        else:
            em.vfr_hud(tu, d["airspeed"], d["groundspeed"], d["heading"], d["throttle"], d["alt"] + h0,
                       d["climb"])
