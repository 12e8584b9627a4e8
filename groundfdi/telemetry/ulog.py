"""PX4 ULog logs (``.ulg``) -> SI signals, read with pyulog.

``TABLE`` is the one mapping: topic -> (signal, field, scale, offset) rows, ``signal = field *
scale + offset``; several rows of one signal in one topic are the field's names in different PX4
releases (the first present wins: ``lat`` 1e-7 deg before v1.14, ``latitude_deg`` since). Every
topic's ``timestamp`` (µs since boot) is the boot clock, the MAVLink decoder's time base. Only
instance 0 of a topic is read (``rpm``: the profile's ``engine_esc_index``). Computed rather than
scaled: ``vehicle_attitude.q`` (Hamilton, body -> NED) to roll, pitch, yaw (scipy's Rotation);
``wind`` / ``wind_estimate`` north/east to speed and direction (towards); the airspeed from
``differential_pressure`` as √(2Δp/ρ0) × ``ASPD_SCALE_1``; ``actuator_outputs.output[n]`` (PWM)
through the profile's maps, ``actuator_servos.control[n]`` (-1..1) first to PWM with the log's
``PWM_MAIN_MINn``/``MAXn`` (else 1000-2000 µs). The airspeed is the indicated (calibrated) field,
or the true one where the profile's ``airspeed_kind`` is TAS.
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import airspeed_from_dp
from .mapping import ServoMap, TelemetryMap
from .onboard import Configure, OnboardError, OnboardLog, Topic, prepare, system_id
from .vehicle import type_name

Row = tuple[str, str, float, float]
_ACC = tuple((f"a{c}", f"accelerometer_m_s2[{i}]", 1.0, 0.0) for i, c in enumerate("xyz"))
_GYR = tuple((f"gyro_{c}", f"gyro_rad[{i}]", 1.0, 0.0) for i, c in enumerate("xyz"))
_GPS: tuple[Row, ...] = (
    ("groundspeed", "vel_m_s", 1.0, 0.0), ("course", "cog_rad", 1.0, 0.0),
    ("lat", "lat", 1e-7, 0.0), ("lat", "latitude_deg", 1.0, 0.0),
    ("lon", "lon", 1e-7, 0.0), ("lon", "longitude_deg", 1.0, 0.0),
    ("alt", "alt", 1e-3, 0.0), ("alt", "altitude_msl_m", 1.0, 0.0))
#: topic -> (signal, field, scale, offset) rows: signal = field * scale + offset (SI, groundfdi.signals)
TABLE: dict[str, tuple[Row, ...]] = {
    "airspeed": (("airspeed", "indicated_airspeed_m_s", 1.0, 0.0), ("airspeed", "true_airspeed_m_s", 1.0, 0.0)),
    "airspeed_validated": (("airspeed", "calibrated_airspeed_m_s", 1.0, 0.0),
                           ("airspeed", "indicated_airspeed_m_s", 1.0, 0.0),
                           ("airspeed", "true_airspeed_m_s", 1.0, 0.0)),
    "differential_pressure": (("press_diff", "differential_pressure_pa", 1.0, 0.0),
                              ("press_diff", "differential_pressure_filtered_pa", 1.0, 0.0)),
    "vehicle_gps_position": _GPS,
    "sensor_gps": _GPS,
    "vehicle_global_position": (("alt", "alt", 1.0, 0.0),),
    "vehicle_local_position": (("vn", "vx", 1.0, 0.0), ("ve", "vy", 1.0, 0.0), ("vd", "vz", 1.0, 0.0)),
    "sensor_combined": _ACC + _GYR,
    "vehicle_angular_velocity": tuple((s, f"xyz[{i}]", 1.0, 0.0) for i, s in enumerate("pqr")),
    "rpm": (("engine_speed", "indicated_frequency_rpm", 1 / 60, 0.0), ("engine_speed", "rpm_estimate", 1 / 60, 0.0)),
    "vehicle_air_data": (("press_abs", "baro_pressure_pa", 1.0, 0.0), ("temperature", "baro_temp_celcius", 1.0, 273.15),
                         ("temperature", "ambient_temperature", 1.0, 273.15), ("alt", "baro_alt_meter", 1.0, 0.0)),
    "airflow_aoa": (("aoa", "aoa_rad", 1.0, 0.0),),
    "airflow_slip": (("ssa", "slip_rad", 1.0, 0.0),),
    "vehicle_attitude_setpoint": (("roll_cmd", "roll_body", 1.0, 0.0),),
    "vehicle_thrust_setpoint": (("throttle", "xyz[0]", 1.0, 0.0),),
    "actuator_controls_0": (("throttle", "control[3]", 1.0, 0.0),),
    # computed: vehicle_attitude.q -> roll, pitch, yaw; wind(_estimate).windspeed_north/east -> wind;
    # differential_pressure -> airspeed; actuator_outputs.output / actuator_servos.control -> PWM maps
}
COMPUTED = ("vehicle_attitude", "wind", "wind_estimate", "actuator_outputs", "actuator_servos")
#: signals with more than one topic, in order of preference (the raw pitot before the selected airspeed,
#: which PX4 replaces by a synthetic one when it rejects the pitot: docs/telemetry.md)
ORDER = {
    "airspeed": ["airspeed", "airspeed_validated", "differential_pressure"],
    **dict.fromkeys(("groundspeed", "course", "lat", "lon"), ["vehicle_gps_position", "sensor_gps"]),
    "alt": ["vehicle_global_position", "vehicle_gps_position", "sensor_gps", "vehicle_air_data"],
    "throttle": ["vehicle_thrust_setpoint", "actuator_controls_0", "actuator_outputs", "actuator_servos"],
    **dict.fromkeys(("wind_speed", "wind_dir_to"), ["wind", "wind_estimate"]),
    **dict.fromkeys(("elevon_left", "elevon_right"), ["actuator_outputs", "actuator_servos"]),
}
_TAS_FIELDS = frozenset({"true_airspeed_m_s"})


def read_ulog(path: str | Path, configure: Configure) -> OnboardLog:
    """Parse a ULog (pyulog reads it whole) into an ``OnboardLog``."""
    from pyulog import ULog

    p = str(path)
    topics = sorted(set(TABLE) | set(COMPUTED))
    noise = io.StringIO()
    try:
        with contextlib.redirect_stdout(noise), contextlib.redirect_stderr(noise):
            ul = ULog(p, topics, disable_str_exceptions=True)
    except Exception as e:  # pyulog raises ULogException, struct and index errors on damaged files
        raise OnboardError(f"{p}: not a readable ULog ({type(e).__name__}: {e})") from None
    params = {k: float(v) for k, v in ul.initial_parameters.items()
              if isinstance(v, (int, float)) and math.isfinite(v)}
    mav = params.get("MAV_TYPE")
    mav = int(mav) if mav is not None and 0 <= mav < 256 else None
    info = ul.msg_info_dict
    vehicle = " ".join(str(info[k]) for k in ("sys_name", "ver_sw_release", "ver_sw") if k in info)
    log = OnboardLog(p, "ULog", "PX4", system_id(params.get("MAV_SYS_ID")),
                     type_name(mav) if mav is not None else None, vehicle.strip(),
                     ul.start_timestamp * 1e-6, [], params)
    conf = configure(log)
    if conf is None:
        return log
    tm, design_hz = conf
    log.stats["corrupt"] = int(bool(getattr(ul, "file_corruption", False)))
    log.stats["dropouts"] = len(getattr(ul, "dropouts", []))
    if log.stats["corrupt"]:
        log.warnings.append(f"{p}: ULog damaged (pyulog found corruption); replayed what it could read")
    streams = _topic_streams(ul, tm, params, log)
    log.samples = prepare(streams, design_hz, ORDER, log)
    log.stats["records"] = sum(st.t.size for st in streams.values())
    return log


def _topic_streams(ul: Any, tm: TelemetryMap, params: dict[str, float], log: OnboardLog) -> dict[str, Topic]:
    """Per mapped topic (instance 0): its samples' times and SI values."""
    want_rpm = tm.engine_esc_index
    out: dict[str, Topic] = {}
    for d in ul.data_list:
        name = d.name
        inst = want_rpm if name == "rpm" else 0
        if d.multi_id != inst or name in out:
            continue
        data = d.data
        if "timestamp" not in data or len(data["timestamp"]) == 0:
            continue
        t = data["timestamp"].astype(float) * 1e-6
        cols: dict[str, np.ndarray] = {}
        fields: dict[str, str] = {}
        for sig, fld, scale, off in TABLE.get(name, ()):
            if sig in cols or fld not in data:
                continue
            if sig == "airspeed" and (fld in _TAS_FIELDS) != (tm.airspeed_kind == "TAS"):
                continue
            cols[sig] = data[fld].astype(float) * scale + off
            fields[sig] = f"{name}.{fld}"
        _computed(name, data, tm, params, cols, fields, log)
        keep = np.ones(t.size, dtype=bool)
        if name in ("vehicle_gps_position", "sensor_gps") and "fix_type" in data:
            keep &= data["fix_type"] >= 3  # no 3D fix: no velocity (as GPS_RAW_INT)
        if not cols or not keep.any():
            continue
        sigs = list(cols)
        out[name] = Topic(t[keep], sigs, fields, np.column_stack([cols[s] for s in sigs])[keep])
    return out


def _euler(data: dict[str, np.ndarray], q: str) -> np.ndarray | None:
    """(yaw, pitch, roll) rows of quaternion field ``q`` (PX4: Hamilton w, x, y, z, body -> NED);
    a quaternion far from unit length (not yet estimated: zeros) gives NaN."""
    from scipy.spatial.transform import Rotation

    if not all(f"{q}[{i}]" in data for i in range(4)):
        return None
    w, x, y, z = (data[f"{q}[{i}]"].astype(float) for i in range(4))
    ok = (w * w + x * x + y * y + z * z) > 0.5
    xyzw = np.column_stack([x, y, z, w])
    xyzw[~ok] = (0.0, 0.0, 0.0, 1.0)
    ypr = Rotation.from_quat(xyzw).as_euler("ZYX")
    ypr[~ok] = np.nan
    return ypr


def _computed(name: str, data: dict[str, np.ndarray], tm: TelemetryMap, params: dict[str, float],
              cols: dict[str, np.ndarray], fields: dict[str, str], log: OnboardLog) -> None:
    if name in ("vehicle_gps_position", "sensor_gps") and "course" in cols:
        cols["course"] = cols["course"] % (2 * np.pi)  # PX4 -pi..pi; GPS_RAW_INT's cog is 0..360 deg
    elif name == "vehicle_attitude" and (ypr := _euler(data, "q")) is not None:
        cols["roll"], cols["pitch"], cols["yaw"] = ypr[:, 2], ypr[:, 1], ypr[:, 0]
        for s in ("roll", "pitch", "yaw"):
            fields[s] = "vehicle_attitude.q"
    elif name == "vehicle_attitude_setpoint" and "roll_cmd" not in cols and (ypr := _euler(data, "q_d")) is not None:
        cols["roll_cmd"] = ypr[:, 2]  # (PX4 v1.14 dropped roll_body)
        fields["roll_cmd"] = "vehicle_attitude_setpoint.q_d"
    elif name in ("wind", "wind_estimate") and "windspeed_north" in data:
        wn, we = data["windspeed_north"].astype(float), data["windspeed_east"].astype(float)
        cols["wind_speed"] = np.hypot(wn, we)
        cols["wind_dir_to"] = np.arctan2(we, wn) % (2 * np.pi)
        fields["wind_speed"] = fields["wind_dir_to"] = f"{name}.windspeed_north,east"
    elif name == "differential_pressure" and "press_diff" in cols and tm.airspeed_kind == "IAS":
        scale = params.get("ASPD_SCALE_1", params.get("ASPD_SCALE", 1.0))
        if scale != 1.0:
            log.params_used["ASPD_SCALE_1"] = f"airspeed from differential_pressure x {scale:g}"
        cols["airspeed"] = airspeed_from_dp(cols["press_diff"]) * scale
        fields["airspeed"] = f"{name}.{fields['press_diff'].split('.', 1)[1]} (sqrt(2 dp / rho0))"
    elif name in ("actuator_outputs", "actuator_servos"):
        maps = {"elevon_left": tm.elevon_left, "elevon_right": tm.elevon_right, "throttle": tm.throttle_servo}
        for sig, sm in maps.items():
            if sm is None:
                continue
            _servo(name, sig, sm, data, params, cols, fields, log)


def _servo(name: str, sig: str, sm: ServoMap, data: dict[str, np.ndarray], params: dict[str, float],
           cols: dict[str, np.ndarray], fields: dict[str, str], log: OnboardLog) -> None:
    n = sm.channel
    if name == "actuator_outputs":
        fld = f"output[{n - 1}]"
        if fld not in data:
            return
        pwm = data[fld].astype(float)
        pwm[(pwm <= 0) | (pwm >= 65535)] = np.nan  # channel not output
    else:
        fld = f"control[{n - 1}]"
        if fld not in data:
            return
        lo, hi = params.get(f"PWM_MAIN_MIN{n}"), params.get(f"PWM_MAIN_MAX{n}")
        if lo is not None and hi is not None and hi > lo:
            log.params_used[f"PWM_MAIN_MIN{n}"] = log.params_used[f"PWM_MAIN_MAX{n}"] = \
                f"{sig}: actuator_servos.control[{n - 1}] -1..1 -> {lo:g}..{hi:g} us"
        else:
            lo, hi = 1000.0, 2000.0
        pwm = (lo + hi) / 2 + data[fld].astype(float) * (hi - lo) / 2
    unit = 0.01 if sig == "throttle" else np.pi / 180
    cols[sig] = (pwm - sm.trim_us) * (sm.sign / sm.us_per_deg * unit)
    fields[sig] = f"{name}.{fld}"
