"""ArduPilot DataFlash logs (``.bin``) -> SI signals, read with pymavlink's ``DFReader_binary``.

``TABLE`` is the one mapping: message -> (signal, field, scale, offset), the value being
``field * scale + offset`` after DFReader's own format multiplier (``L`` 1e-7 deg, ``c`` 0.01 ...).
Every message's ``TimeUS`` (µs since boot; ``TimeMS`` in old logs) is the boot clock, the time
base of the MAVLink decoder's ``time_boot_ms``. Instances: only the first sensor (``I`` = 0, EKF
core ``C`` = 0; RPM instance = the profile's ``engine_esc_index``); ASP2 (a second pitot, older
logs) feeds the airspeed only while ARSP is silent, GPS altitude only while POS is. A quiet NaN
(ArduPilot's "no value") is skipped. RCOU channels go through the profile's PWM maps; where the
profile gives none, ``SERVOn_FUNCTION`` (77 left elevon, 78 right, 70 throttle), ``SERVOn_TRIM``
and ``SERVOn_REVERSED`` from the log's parameters make one (reported in ``params_used``).
DFReader's own messages about skipped bytes are counted, not printed.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..atmosphere import isa_density, tas_from_ias
from ..units import DEG2RAD
from .mapping import ServoMap, TelemetryMap
from .onboard import (
    Configure,
    Decimator,
    OnboardError,
    OnboardLog,
    Sample,
    Sources,
    Updates,
    servo_map_from_params,
    source_rates,
    timed_stream,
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
            ("gyro_x", "GyrX", 1.0, 0.0), ("gyro_y", "GyrY", 1.0, 0.0), ("gyro_z", "GyrZ", 1.0, 0.0)),
    "ATT": (("roll", "Roll", DEG2RAD, 0.0), ("pitch", "Pitch", DEG2RAD, 0.0), ("yaw", "Yaw", DEG2RAD, 0.0)),
    "RATE": (("p", "R", DEG2RAD, 0.0), ("q", "P", DEG2RAD, 0.0), ("r", "Y", DEG2RAD, 0.0)),
    "BARO": (("press_abs", "Press", 1.0, 0.0), ("temperature", "Temp", 1.0, 273.15)),
    "RPM": (("engine_speed", "rpm1", 1 / 60, 0.0),),
    "AOA": (("aoa", "AOA", DEG2RAD, 0.0), ("ssa", "SSA", DEG2RAD, 0.0)),
    "CTUN": (("roll_cmd", "NavRoll", DEG2RAD, 0.0), ("throttle", "ThO", 0.01, 0.0)),
    "XKF1": (("vn", "VN", 1.0, 0.0), ("ve", "VE", 1.0, 0.0), ("vd", "VD", 1.0, 0.0)),
    # XKF2.VWN/VWE (wind velocity, towards) -> wind_speed, wind_dir_to; RCOU.Cn -> the PWM maps
}
#: signals with more than one message, in order of preference
ORDER = {"airspeed": ["ARSP", "ASP2"], "alt": ["POS", "GPS"]}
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
    sysid = int(params.get("SYSID_THISMAV", 1) or 1)
    log = OnboardLog(p, "DataFlash", "ArduPilot", sysid, mav_type, vehicle, start, [], params)
    conf = configure(log)
    if conf is None:
        reader.close()
        return log
    tm, design_hz = conf
    handlers = _Handlers(tm, params, log)
    feeds = {m: [r[0] for r in rows] for m, rows in TABLE.items()}
    feeds["RCOU"] = [sig for sig, _ in handlers.servo_sigs]
    feeds["XKF2"] = ["wind_speed", "wind_dir_to"]
    dec = Decimator(source_rates(feeds, design_hz))
    log.samples = timed_stream(_records(reader, handlers, counter, log), dec, Sources(ORDER), log,
                               handlers.names)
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


class _Handlers:
    """One record -> updates, compiled once per message format (column positions, multipliers)."""

    def __init__(self, tm: TelemetryMap, params: dict[str, float], log: OnboardLog) -> None:
        self.tm = tm
        self.cache: dict[Any, Callable[[list[Any]], tuple[float, Updates] | None] | None] = {}
        self.names: dict[tuple[str, str], str] = {}
        self.servo_sigs: list[tuple[str, ServoMap]] = []
        base = {"elevon_left": tm.elevon_left, "elevon_right": tm.elevon_right, "throttle": tm.throttle_servo}
        for sig, func in SERVO_FUNCTIONS.items():
            ch = next((n for n in range(1, 17) if params.get(f"SERVO{n}_FUNCTION") == func), None)
            if base[sig] is not None:
                self.servo_sigs.append((sig, base[sig]))  # type: ignore[arg-type]
            elif ch is not None and sig != "throttle":
                trim = params.get(f"SERVO{ch}_TRIM")
                rev = bool(params.get(f"SERVO{ch}_REVERSED", 0))
                sm = servo_map_from_params(ch, trim, rev, None)
                self.servo_sigs.append((sig, sm))
                log.params_used[f"SERVO{ch}_FUNCTION"] = f"{sig} on RCOU.C{ch}"
                if trim is not None:
                    log.params_used[f"SERVO{ch}_TRIM"] = f"{sig} trim {trim:g} us"
                if rev:
                    log.params_used[f"SERVO{ch}_REVERSED"] = f"{sig} sign -1"
        for sig, sm in self.servo_sigs:
            self.names[("RCOU", sig)] = f"RCOU.C{sm.channel}"

    def compile(self, fmt: Any) -> Callable[[list[Any]], tuple[float, Updates] | None] | None:
        name = fmt.name
        cols = fmt.colhash
        if "TimeUS" in cols:
            ti, tscale = cols["TimeUS"], 1e-6
        elif "TimeMS" in cols:
            ti, tscale = cols["TimeMS"], 1e-3
        else:
            return None
        rows: tuple[Row, ...] = TABLE.get(name, ())
        inst_col, want = ("C", 0) if name.startswith("XKF") else ("I", 0)
        if name == "RPM" and "RPM" in cols:
            rows, want = (RPM_NEW,), self.tm.engine_esc_index
        elif name == "RPM" and self.tm.engine_esc_index:  # rpm1 / rpm2 in older logs
            rows = (("engine_speed", f"rpm{self.tm.engine_esc_index + 1}", 1 / 60, 0.0),)
        ii = cols.get(inst_col)
        if name == "RCOU":
            prepared = [(sig, cols[f"C{sm.channel}"], sm.trim_us, sm.sign / sm.us_per_deg *
                         (0.01 if sig == "throttle" else DEG2RAD)) for sig, sm in self.servo_sigs
                        if f"C{sm.channel}" in cols]
            if not prepared:
                return None

            def servo(el: list[Any]) -> tuple[float, Updates] | None:
                out = [(sig, (el[i] - trim) * gain) for sig, i, trim, gain in prepared if 0 < el[i] < 65535]
                return el[ti] * tscale, out

            return servo
        if name == "XKF2":
            if "VWN" not in cols or "VWE" not in cols:
                return None
            iwn, iwe = cols["VWN"], cols["VWE"]

            def wind(el: list[Any]) -> tuple[float, Updates] | None:
                if ii is not None and el[ii] != want:
                    return None
                wn, we = el[iwn], el[iwe]
                return el[ti] * tscale, [("wind_speed", math.hypot(wn, we)),
                                         ("wind_dir_to", math.atan2(we, wn) % (2 * math.pi))]

            self.names[(name, "wind_speed")] = self.names[(name, "wind_dir_to")] = "XKF2.VWN,VWE"
            return wind
        prepared2 = []
        for sig, col, scale, offset in rows:
            if col in cols:
                i = cols[col]
                mult = fmt.msg_mults[i] or 1.0
                prepared2.append((sig, i, mult * scale, offset))
                self.names[(name, sig)] = f"{name}.{col}"
        if not prepared2:
            return None
        gps = name == "GPS" and "Status" in cols
        ist = cols.get("Status", 0)

        def handler(el: list[Any]) -> tuple[float, Updates] | None:
            if ii is not None and el[ii] != want:
                return None
            if gps and el[ist] < 3:  # no 3D fix: no velocity (as GPS_RAW_INT)
                return None
            out = [(sig, el[i] * k + off) for sig, i, k, off in prepared2]
            return el[ti] * tscale, [u for u in out if u[1] == u[1]]  # (a quiet NaN: no value)

        return handler


def _records(reader: Any, handlers: _Handlers, counter: _Counter, log: OnboardLog) -> Iterator[Sample]:
    """(t, message type, updates) of every mapped record, in log order."""
    cache = handlers.cache
    compile_ = handlers.compile
    stats = log.stats
    n = 0
    tas = handlers.tm.airspeed_kind == "TAS"
    alt = math.nan  # the last altitude, for ARSP's EAS -> TAS
    recv = reader.recv_msg
    out, err = sys.stdout, sys.stderr
    try:
        while True:
            sys.stdout = sys.stderr = counter  # type: ignore[assignment]
            try:
                m = recv()
            except Exception as e:  # a record DFReader cannot recover from: the rest is unreadable
                log.warnings.append(f"{log.path}: DataFlash unreadable after byte {reader.offset} "
                                    f"({type(e).__name__}); replayed up to there")
                stats["unreadable_tail"] = 1
                break
            finally:
                sys.stdout, sys.stderr = out, err
            if m is None:
                break
            n += 1
            fmt = m.fmt
            h = cache.get(fmt, False)  # (per format object: a FMT may redefine a type)
            if h is False:
                h = cache[fmt] = compile_(fmt) if fmt.name in _MAPPED else None
            if h is None:
                continue
            try:
                r = h(m._elements)
            except (TypeError, IndexError):  # a field of the wrong kind in a damaged record
                stats["bad_records"] = stats.get("bad_records", 0) + 1
                continue
            if r is None or not r[1]:
                continue
            if tas:
                for k, v in r[1]:
                    if k == "alt":
                        alt = v
                if fmt.name in ("ARSP", "ASP2"):  # ArduPilot logs the pitot's EAS
                    rho = isa_density(alt) if alt == alt else math.nan
                    r[1][:] = [(k, tas_from_ias(v, rho) if k == "airspeed" else v) for k, v in r[1]
                               if k != "airspeed" or rho == rho]
            yield r[0], fmt.name, r[1]
    finally:
        stats["records"] = n
        stats["skipped_bytes"] = counter.skipped_bytes
        reader.close()


_MAPPED = frozenset(TABLE) | {"RCOU", "XKF2"}
