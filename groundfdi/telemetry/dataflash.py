"""ArduPilot DataFlash logs (``.bin``) -> SI signals, read with pymavlink's ``DFReader_binary``.

``TABLE`` is the one mapping: message -> (signal, field, scale, offset), the value being
``field * scale + offset`` after DFReader's own format multiplier (``L`` 1e-7 deg, ``c`` 0.01 ...).
Every message's ``TimeUS`` (µs since boot; ``TimeMS`` in old logs) is the boot clock, the time
base of the MAVLink decoder's ``time_boot_ms``. Instances: only the first sensor (``I`` = 0, EKF
core ``C`` = 0; RPM instance = the profile's ``engine_esc_index``); ASP2 (a second pitot, older
logs) feeds the airspeed only while ARSP is silent, GPS altitude only while POS is (``ORDER``). A
quiet NaN (ArduPilot's "no value") is skipped. RCOU channels go through the profile's PWM maps;
where the profile gives none, ``SERVOn_FUNCTION`` (77 left elevon, 78 right), ``SERVOn_TRIM`` and
``SERVOn_REVERSED`` from the log's parameters make one, and for the throttle (70; after CTUN.ThO)
``SERVOn_MIN`` .. ``SERVOn_MAX`` as 0 .. 100 % (reported in ``params_used``).

DFReader reads the formats (FMT, FMTU), indexes every type's records (its fast indexer skips
bytes that are not a record), finds the parameters, banner and vehicle type (PARM, MSG, VER); the
mapped messages are then unpacked whole with numpy from DFReader's index and formats, one array
per field, and merged in file order (``onboard.prepare``). DFReader's prints are counted, not shown.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import isa_density, tas_from_ias
from ..units import DEG2RAD
from .mapping import ServoMap, TelemetryMap
from .onboard import (
    Configure,
    OnboardError,
    OnboardLog,
    Topic,
    prepare,
    servo_map_from_params,
    system_id,
)
from .vehicle import type_name

Row = tuple[str, str, float, float]
#: message -> (signal, field, scale, offset) rows: signal = field * scale + offset (SI, groundfdi.signals)
TABLE: dict[str, tuple[Row, ...]] = {
    "ARSP": (("airspeed", "Airspeed", 1.0, 0.0), ("press_diff", "DiffPress", 1.0, 0.0)),  # (EAS: x sqrt(rho0/rho)
    # for a TAS profile, rho from the last altitude)
    "ASP2": (("airspeed", "Airspeed", 1.0, 0.0),),
    "GPS": (("groundspeed", "Spd", 1.0, 0.0), ("course", "GCrs", DEG2RAD, 0.0), ("lat", "Lat", 1.0, 0.0),
            ("lon", "Lng", 1.0, 0.0), ("alt", "Alt", 1.0, 0.0)),
    "POS": (("alt", "Alt", 1.0, 0.0),),
    "IMU": (("ax", "AccX", 1.0, 0.0), ("ay", "AccY", 1.0, 0.0), ("az", "AccZ", 1.0, 0.0),
            ("gyro_x", "GyrX", 1.0, 0.0), ("gyro_y", "GyrY", 1.0, 0.0), ("gyro_z", "GyrZ", 1.0, 0.0),
            ("p", "GyrX", 1.0, 0.0), ("q", "GyrY", 1.0, 0.0), ("r", "GyrZ", 1.0, 0.0)),  # (body rates without RATE)
    "ATT": (("roll", "Roll", DEG2RAD, 0.0), ("pitch", "Pitch", DEG2RAD, 0.0), ("yaw", "Yaw", DEG2RAD, 0.0)),
    "RATE": (("p", "R", DEG2RAD, 0.0), ("q", "P", DEG2RAD, 0.0), ("r", "Y", DEG2RAD, 0.0)),
    "BARO": (("press_abs", "Press", 1.0, 0.0), ("temperature", "Temp", 1.0, 273.15)),
    "RPM": (("engine_speed", "rpm1", 1 / 60, 0.0),),
    "AOA": (("aoa", "AOA", DEG2RAD, 0.0), ("ssa", "SSA", DEG2RAD, 0.0)),
    "CTUN": (("roll_cmd", "NavRoll", DEG2RAD, 0.0), ("throttle", "ThO", 0.01, 0.0), ("throttle", "ThrOut", 0.01, 0.0)),
    "XKF1": (("vn", "VN", 1.0, 0.0), ("ve", "VE", 1.0, 0.0), ("vd", "VD", 1.0, 0.0)),
    # XKF2.VWN/VWE (wind velocity, towards) -> wind_speed, wind_dir_to; RCOU.Cn -> the PWM maps
}
#: signals with more than one message, in order of preference
#: (RATE, the attitude controller's rates, is not logged in ArduPlane's fixed-wing modes: the body rates
#: come from IMU's gyro there, as ATTITUDE.rollspeed is the AHRS gyro)
ORDER = {"airspeed": ["ARSP", "ASP2"], "alt": ["POS", "GPS"], "throttle": ["CTUN", "RCOU"],
         **dict.fromkeys(("p", "q", "r"), ["RATE", "IMU"])}
#: newer RPM logs: one record per sensor, ``I`` and ``RPM`` (rev/min)
RPM_NEW = ("engine_speed", "RPM", 1 / 60, 0.0)
#: SERVOn_FUNCTION values (ArduPilot SRV_Channel::Aux_servo_function_t)
SERVO_FUNCTIONS = {"elevon_left": 77, "elevon_right": 78, "throttle": 70}
#: vehicle types of the firmware's MSG banner (DFReader's own rule) and of VER.BU
_BANNERS = (("Plane", "FIXED_WING"), ("Copter", "QUADROTOR"), ("Rover", "GROUND_ROVER"),
            ("ArduSub", "SUBMARINE"), ("Blimp", "AIRSHIP"), ("Antenna", "ANTENNA_TRACKER"))


class _Counter:
    """Takes DFReader's prints ("Skipped N bad bytes ...") and counts them."""

    def __init__(self) -> None:
        self.skipped_bytes = 0
        self.notes = 0

    def write(self, s: str) -> int:
        if s.startswith("Skipped "):
            try:
                self.skipped_bytes += int(s.split()[1])
            except (IndexError, ValueError):
                pass
        elif s.strip():
            self.notes += 1
        return len(s)

    def flush(self) -> None:
        pass


def _quiet(fn: Callable[[], Any], sink: _Counter) -> Any:
    out, err = sys.stdout, sys.stderr
    sys.stdout = sys.stderr = sink  # type: ignore[assignment]
    try:
        return fn()
    finally:
        sys.stdout, sys.stderr = out, err


def read_dataflash(path: str | Path, configure: Configure) -> OnboardLog:
    """Open a DataFlash log; its samples are read as they are consumed."""
    from pymavlink import DFReader

    counter = _Counter()
    p = str(path)
    try:
        reader = _quiet(lambda: DFReader.DFReader_binary(p, zero_time_base=True), counter)
    except Exception as e:  # DFReader raises what it meets: struct errors, bad FMT, index errors
        raise OnboardError(f"{p}: not a readable DataFlash log ({type(e).__name__}: {e})") from None
    params, vehicle, mav_type, start = _header(reader, counter)
    sysid = system_id(params.get("SYSID_THISMAV"))
    log = OnboardLog(p, "DataFlash", "ArduPilot", sysid, mav_type, vehicle, start, [], params)
    conf = configure(log)
    if conf is None:
        reader.close()
        return log
    tm, design_hz = conf
    try:
        topics = _topics(reader, tm, params, log)
    except (ValueError, TypeError, IndexError, KeyError) as e:  # formats DFReader accepted but numpy cannot lay out
        raise OnboardError(f"{p}: DataFlash formats not readable ({type(e).__name__}: {e})") from None
    finally:
        reader.close()
    if topics:  # (a data record before the first PARM / MSG: the log starts there)
        log.start_s = min(log.start_s, *(float(tp.t.min()) for tp in topics.values()))
    log.samples = prepare(topics, design_hz, ORDER, log)
    return log


def _header(reader: Any, counter: _Counter) -> tuple[dict[str, float], str, str | None, float]:
    """Parameters, firmware banner, vehicle type and the first record's boot time (one pass over
    PARM, MSG, VER through DFReader's index, then rewound)."""
    params: dict[str, float] = {}
    vehicle, mav_type = "", None
    start: float | None = None

    def scan() -> None:
        nonlocal vehicle, mav_type, start
        while True:
            m = reader.recv_match(type=["PARM", "MSG", "VER"])
            if m is None:
                return
            t = _time_of(m)
            if t is not None and start is None:
                start = t
            kind = m.get_type()
            if kind == "PARM":
                name, value = getattr(m, "Name", None), getattr(m, "Value", None)
                if isinstance(name, str) and isinstance(value, (int, float)) and math.isfinite(value):
                    params[name] = float(value)
            elif kind == "MSG" and not vehicle:
                text = str(getattr(m, "Message", ""))
                for word, mt in _BANNERS:
                    if word in text:
                        vehicle, mav_type = text, mt
                        break
            elif kind == "VER" and mav_type is None:
                bu = {1: 10, 2: 2, 3: 1, 4: 5, 7: 12, 12: 7, 13: 4}.get(getattr(m, "BU", -1))
                mav_type = type_name(bu) if bu is not None else None

    try:
        _quiet(scan, counter)
    except Exception:  # a damaged header: what was read is kept, the data pass says the rest
        pass
    reader.rewind()
    first = _quiet(reader.recv_msg, counter) if start is None else None
    while first is not None and start is None:
        start = _time_of(first)
        first = _quiet(reader.recv_msg, counter) if start is None else None
    reader.rewind()
    return params, vehicle, mav_type, 0.0 if start is None else start


def _time_of(m: Any) -> float | None:
    cols = m.fmt.colhash
    if "TimeUS" in cols:
        return m._elements[cols["TimeUS"]] * 1e-6
    if "TimeMS" in cols:
        return m._elements[cols["TimeMS"]] * 1e-3
    return None


_NP = {"b": "i1", "B": "u1", "h": "i2", "H": "u2", "i": "i4", "I": "u4", "q": "i8", "Q": "u8", "f": "f4", "d": "f8",
       "e": "f2"}


def _dtype(msg_struct: str) -> np.dtype:
    """numpy's packed little-endian layout of a DFReader format's ``struct`` string ("<QBff4s")."""
    fields = []
    for i, (count, code) in enumerate(re.findall(r"(\d*)([a-zA-Z?])", msg_struct.lstrip("<"))):
        fields.append((f"f{i}", f"S{count or 1}" if code == "s" else "<" + _NP[code]))
    return np.dtype(fields)


def _topics(reader: Any, tm: TelemetryMap, params: dict[str, float], log: OnboardLog) -> dict[str, Topic]:
    """Every mapped message, read whole through DFReader's index (its offsets of each type's records)
    and its formats: one array per field, the table's conversion applied."""
    buf = np.frombuffer(reader.data_map, dtype=np.uint8)
    servo = _servo_maps(tm, params, log)
    out: dict[str, Topic] = {}
    used = 0
    for type_id, fmt in list(reader.formats.items()):
        offs = np.asarray(reader.offsets[type_id] if type_id < len(reader.offsets) else [], dtype=np.int64)
        used += offs.size * fmt.len
        name = fmt.name
        if name not in _MAPPED or name in out or not offs.size:
            continue
        offs = offs[offs + fmt.len <= buf.size]  # (a record cut by the end of the file)
        dt = _dtype(fmt.msg_struct)
        if dt.itemsize != fmt.len - 3 or not offs.size:
            continue
        rec = buf[offs[:, None] + 3 + np.arange(dt.itemsize)].view(dt).reshape(-1)
        cols = fmt.colhash

        def col(c: str, rec: np.ndarray = rec, cols: dict[str, int] = cols, fmt: Any = fmt) -> np.ndarray:
            i = cols[c]
            return rec[f"f{i}"].astype(float) * (fmt.msg_mults[i] or 1.0)

        if "TimeUS" in cols:
            t = rec[f"f{cols['TimeUS']}"].astype(float) * 1e-6
        elif "TimeMS" in cols:
            t = rec[f"f{cols['TimeMS']}"].astype(float) * 1e-3
        else:
            continue
        keep = np.ones(t.size, dtype=bool)
        inst, want = ("C", 0) if name.startswith("XKF") else ("I", 0)
        rows: tuple[Row, ...] = TABLE.get(name, ())
        if name == "RPM" and "RPM" in cols:
            rows, want = (RPM_NEW,), tm.engine_esc_index
        elif name == "RPM" and tm.engine_esc_index:  # rpm1 / rpm2 in older logs
            rows = (("engine_speed", f"rpm{tm.engine_esc_index + 1}", 1 / 60, 0.0),)
        if inst in cols:
            keep &= col(inst) == want
        if name == "GPS" and "Status" in cols:
            keep &= col("Status") >= 3  # no 3D fix: no velocity (as GPS_RAW_INT)
        values: dict[str, np.ndarray] = {}
        fields: dict[str, str] = {}
        for sig, c, scale, off in rows:
            if c in cols and sig not in values:
                values[sig] = col(c) * scale + off
                fields[sig] = f"{name}.{c}"
        if name == "XKF2" and "VWN" in cols and "VWE" in cols:
            wn, we = col("VWN"), col("VWE")
            values["wind_speed"], values["wind_dir_to"] = np.hypot(wn, we), np.arctan2(we, wn) % (2 * math.pi)
            fields["wind_speed"] = fields["wind_dir_to"] = "XKF2.VWN,VWE"
        if name == "RCOU":
            for sig, sm in servo:
                c = f"C{sm.channel}"
                if c in cols:
                    pwm = col(c)
                    pwm[(pwm <= 0) | (pwm >= 65535)] = np.nan  # channel not output
                    values[sig] = (pwm - sm.trim_us) * (sm.sign / sm.us_per_deg * (0.01 if sig == "throttle"
                                                                                  else DEG2RAD))
                    fields[sig] = f"RCOU.{c}"
        if not values or not keep.any():
            continue
        sigs = list(values)
        out[name] = Topic(t[keep], sigs, fields, np.column_stack([values[k] for k in sigs])[keep], offs[keep])
    log.stats["records"] = int(sum(np.asarray(o).size for o in reader.offsets)) if reader.offsets else 0
    log.stats["skipped_bytes"] = max(0, buf.size - used)
    if tm.airspeed_kind == "TAS":
        _eas_to_tas(out)
    return out


def _eas_to_tas(topics: dict[str, Topic]) -> None:
    """ArduPilot logs the pitot's EAS; a TAS profile gets it x sqrt(rho0 / rho), rho the ISA density
    at the last altitude logged before each sample (POS, else GPS); none yet: no airspeed."""
    src = topics.get("POS") or topics.get("GPS")
    for name in ("ARSP", "ASP2"):
        tp = topics.get(name)
        if tp is None or "airspeed" not in tp.signals:
            continue
        j = tp.signals.index("airspeed")
        if src is None or "alt" not in src.signals:
            tp.values[:, j] = np.nan
            continue
        alt = src.values[:, src.signals.index("alt")]
        k = np.searchsorted(src.t, tp.t, side="right") - 1
        rho = np.array([isa_density(a) for a in alt[np.clip(k, 0, None)].tolist()])
        tp.values[:, j] = np.where(k >= 0, [tas_from_ias(v, r) for v, r in zip(tp.values[:, j].tolist(),
                                                                            rho.tolist(), strict=True)], np.nan)


def _servo_maps(tm: TelemetryMap, params: dict[str, float], log: OnboardLog) -> list[tuple[str, ServoMap]]:
    """RCOU channel maps: the profile's, else from SERVOn_FUNCTION / _TRIM / _REVERSED (reported)."""
    out: list[tuple[str, ServoMap]] = []
    base = {"elevon_left": tm.elevon_left, "elevon_right": tm.elevon_right, "throttle": tm.throttle_servo}
    for sig, func in SERVO_FUNCTIONS.items():
        sm = base[sig]
        if sm is not None:
            out.append((sig, sm))
            continue
        ch = next((n for n in range(1, 17) if params.get(f"SERVO{n}_FUNCTION") == func), None)
        if ch is None:
            continue
        if sig == "throttle":  # ArduPilot maps 0..100 % throttle onto SERVOn_MIN..SERVOn_MAX
            lo, hi = params.get(f"SERVO{ch}_MIN"), params.get(f"SERVO{ch}_MAX")
            if lo is not None and hi is not None and hi > lo:
                out.append((sig, ServoMap(channel=ch, trim_us=lo, us_per_deg=(hi - lo) / 100.0)))
                log.params_used[f"SERVO{ch}_MIN"] = log.params_used[f"SERVO{ch}_MAX"] = \
                    f"throttle on RCOU.C{ch}: {lo:g}..{hi:g} us = 0..100 %"
                log.params_used[f"SERVO{ch}_FUNCTION"] = f"throttle on RCOU.C{ch}"
            continue
        trim = params.get(f"SERVO{ch}_TRIM")
        rev = bool(params.get(f"SERVO{ch}_REVERSED", 0))
        out.append((sig, servo_map_from_params(ch, trim, rev, None)))
        log.params_used[f"SERVO{ch}_FUNCTION"] = f"{sig} on RCOU.C{ch}"
        if trim is not None:
            log.params_used[f"SERVO{ch}_TRIM"] = f"{sig} trim {trim:g} us"
        if rev:
            log.params_used[f"SERVO{ch}_REVERSED"] = f"{sig} sign -1"
    return out


_MAPPED = frozenset(TABLE) | {"RCOU", "XKF2"}
