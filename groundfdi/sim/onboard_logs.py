"""The simulators' flights as onboard logs: ArduPilot DataFlash ``.bin`` and PX4 ULog ``.ulg``.

A scenario runs as for a ``.tlog`` (``sim.simulate``); its MAVLink messages are then written as the
records an autopilot would log of the same samples, with the same truth file: ATTITUDE -> ATT +
RATE (DataFlash), vehicle_attitude + vehicle_angular_velocity (ULog), VFR_HUD -> ARSP + CTUN /
airspeed + vehicle_thrust_setpoint, and so on (the inverse of ``telemetry.dataflash.TABLE`` and
``telemetry.ulog.TABLE``). Each record's time is the sample's boot time: the message's own boot
clock, or for a message without one (VFR_HUD, RPM, WIND, NAV_CONTROLLER_OUTPUT) its record time
minus the last timed message's offset. The log starts at the boot time of the tlog's first record,
so truth times (seconds since the first record) hold for all three formats.

``DataFlashWriter`` writes FMT, UNIT, MULT, FMTU and data records (the format of ArduPilot's
AP_Logger: header 0xA3 0x95, type id, packed little-endian fields); ``ULogWriter`` the ULog file
format (docs.px4.io "ULog File Format": header, flag bits, formats, info, parameters,
subscriptions, data). Records carry the columns groundfdi reads and a few more, not every column
of a real log (files stay small); RCOU and actuator_outputs carry the first four channels.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..atmosphere import ias_from_tas, isa_density, tas_from_ias
from ..telemetry.clock import boot_time
from ..telemetry.onboard import ULOG_MAGIC, Decimator
from ..telemetry.tlog import tlog_records

_DF_TYPES = {"b": "b", "B": "B", "h": "h", "H": "H", "i": "i", "I": "I", "f": "f", "d": "d", "n": "4s",
             "N": "16s", "Z": "64s", "c": "h", "C": "H", "e": "i", "E": "I", "L": "i", "q": "q", "Q": "Q", "M": "B"}
_DF_SCALE = {"c": 100, "C": 100, "e": 100, "E": 100, "L": 1e7}
NAN = float("nan")
CHANNELS = 4
GPS_EPOCH_UNIX = 315_964_800  # 1980-01-06, GPS week 0
LEAP_SECONDS = 18  # GPS - UTC since 2017
#: ArduPlane writes CTUN in its 25 Hz logging task (ArduPlane/Plane.cpp ``update_logging25``); PX4's
#: default logger takes vehicle_thrust_setpoint every 20 ms (src/modules/logger/logged_topics.cpp)
CTUN_HZ = 25.0
THRUST_SETPOINT_HZ = 50.0
#: an onboard copy of a flight with faults runs this long past the last one's detection window
#: (time for a late or wrongly isolated alarm to show), and at least this long past a fault's end
AFTER_DETECTION_S = 20.0
AFTER_END_S = 10.0


def onboard_span(faults: list[dict[str, Any]]) -> float | None:
    """Seconds since the first record an onboard copy of a flight with truth ``faults`` (the truth
    file's dicts) is written for (``simulate``: the onboard logs of replay_logs stay small); None:
    the whole flight (no fault)."""
    ends = []
    for f in faults:
        ends.append(f["t_start"] + f.get("detect_within_s", 60.0) + AFTER_DETECTION_S)
        if f.get("t_end") is not None:
            ends.append(f["t_end"] + AFTER_END_S)
    return max(ends) if ends else None


class DataFlashWriter:
    """Packs DataFlash records (``add_format`` once per message, then ``write``)."""

    HEAD = b"\xa3\x95"

    def __init__(self) -> None:
        self.out = bytearray()
        self.formats: dict[str, tuple[int, str, struct.Struct]] = {}
        self._fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
        self.add_format("UNIT", "QbZ", "TimeUS,Id,Label")
        self.add_format("MULT", "Qbd", "TimeUS,Id,Mult")
        self.add_format("FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds")

    def _fmt(self, type_id: int, name: str, fmt: str, cols: str) -> None:
        st = struct.Struct("<" + "".join(_DF_TYPES[c] for c in fmt))
        self.formats[name] = (type_id, fmt, st)
        body = struct.pack("<BB4s16s64s", type_id, st.size + 3, name.encode(), fmt.encode(), cols.encode())
        self.out += self.HEAD + b"\x80" + body

    def add_format(self, name: str, fmt: str, cols: str, units: str = "", mults: str = "") -> None:
        self._fmt(0x81 + len(self.formats) - 1, name, fmt, cols)
        if units:
            self.write("FMTU", 0.0, self.formats[name][0], units, mults)

    def write(self, name: str, time_us: float, *values: Any) -> None:
        type_id, fmt, st = self.formats[name]
        vals: list[Any] = [int(round(time_us))]
        for c, v in zip(fmt[1:], values, strict=True):
            if c in _DF_SCALE:
                v = int(round(v * _DF_SCALE[c]))
            elif c in "nNZ":
                v = v.encode() if isinstance(v, str) else v
            elif c in "bBhHiIqQM":
                v = int(v)
            vals.append(v)
        self.out += self.HEAD + bytes([type_id]) + st.pack(*vals)


_ULOG_TYPES = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h", "uint32_t": "I", "int32_t": "i",
               "uint64_t": "Q", "int64_t": "q", "float": "f", "double": "d", "bool": "?"}


class ULogWriter:
    """Packs a ULog: ``add_topic`` (format + subscription) for each topic, then ``write``."""

    def __init__(self, start_us: int) -> None:
        self.head = bytearray(ULOG_MAGIC + b"\x01" + struct.pack("<Q", start_us))
        self.head += self._msg(b"B", bytes(8) + bytes(8) + bytes(24))  # flag bits: no compat/incompat flags
        self.data = bytearray()
        self.topics: dict[str, tuple[int, struct.Struct]] = {}

    @staticmethod
    def _msg(kind: bytes, body: bytes) -> bytes:
        return struct.pack("<H", len(body)) + kind + body

    def info(self, key: str, value: str) -> None:
        k = f"char[{len(value)}] {key}".encode()
        self.head += self._msg(b"I", bytes([len(k)]) + k + value.encode())

    def param(self, name: str, value: float | int) -> None:
        typ, code = ("int32_t", "<i") if isinstance(value, int) else ("float", "<f")
        k = f"{typ} {name}".encode()
        self.head += self._msg(b"P", bytes([len(k)]) + k + struct.pack(code, value))

    def add_topic(self, name: str, fields: list[tuple[str, str]]) -> None:
        """``fields``: (type, name) after the timestamp, a type like ``float[4]`` for an array."""
        spec = "uint64_t timestamp;" + "".join(f"{t} {n};" for t, n in fields)
        self.head += self._msg(b"F", f"{name}:{spec}".encode())
        code = "<Q"
        for t, _ in fields:
            base, _, count = t.partition("[")
            code += (count.rstrip("]") if count else "") + _ULOG_TYPES[base]
        msg_id = len(self.topics)
        self.topics[name] = (msg_id, struct.Struct(code))
        self.data += self._msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())

    def write(self, name: str, time_us: float, *values: Any) -> None:
        msg_id, st = self.topics[name]
        self.data += self._msg(b"D", struct.pack("<H", msg_id) + st.pack(int(round(time_us)), *values))

    def getvalue(self) -> bytes:
        return bytes(self.head + self.data)


# ---------------------------------------------------------------- the flight's messages -> records
_DF_FORMATS = [  # name, format, columns, units, multipliers (ArduPilot's column names and units)
    ("PARM", "QNf", "TimeUS,Name,Value", "s--", "F--"),
    ("MSG", "QZ", "TimeUS,Message", "s-", "F-"),
    ("ATT", "Qfff", "TimeUS,Roll,Pitch,Yaw", "sddh", "F000"),
    ("RATE", "Qfff", "TimeUS,R,P,Y", "skkk", "F000"),
    ("ARSP", "QBffc", "TimeUS,I,Airspeed,DiffPress,Temp", "s#nPO", "F000B"),
    ("CTUN", "Qff", "TimeUS,NavRoll,ThO", "sd%", "F00"),
    ("GPS", "QBBIHLLefff", "TimeUS,I,Status,GMS,GWk,Lat,Lng,Alt,Spd,GCrs,VZ", "s#---DUmnhn", "F----GGB000"),
    ("POS", "QLLff", "TimeUS,Lat,Lng,Alt,RelHomeAlt", "sDUmm", "FGG00"),
    ("XKF1", "QBfff", "TimeUS,C,VN,VE,VD", "s#nnn", "F-000"),
    ("XKF2", "QBff", "TimeUS,C,VWN,VWE", "s#nn", "F-00"),
    ("IMU", "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ", "s#EEEooo", "F-000000"),
    ("BARO", "QBffc", "TimeUS,I,Alt,Press,Temp", "s#mPO", "F-000B"),
    ("RPM", "Qff", "TimeUS,rpm1,rpm2", "sqq", "F00"),
    ("AOA", "Qff", "TimeUS,AOA,SSA", "sdd", "F00"),
    ("RCOU", "Q" + "H" * CHANNELS, "TimeUS," + ",".join(f"C{i}" for i in range(1, CHANNELS + 1)),
     "s" + "Y" * CHANNELS, "F" + "0" * CHANNELS),
]
_DF_UNITS = {"s": "s", "d": "deg", "k": "deg/s", "n": "m/s", "P": "Pa", "O": "degC", "%": "%", "D": "deglatitude",
             "U": "deglongitude", "m": "m", "h": "degheading", "E": "rad/s", "o": "m/s/s", "q": "rpm", "Y": "us",
             "#": "instance", "-": ""}
_DF_MULTS = {"F": 1e-6, "0": 1.0, "B": 1e-2, "G": 1e-7, "-": 0.0}
_ULOG_TOPICS: list[tuple[str, list[tuple[str, str]]]] = [
    ("vehicle_attitude", [("float[4]", "q")]),
    ("vehicle_angular_velocity", [("float[3]", "xyz")]),
    ("airspeed", [("float", "indicated_airspeed_m_s"), ("float", "true_airspeed_m_s"),
                  ("float", "air_temperature_celsius"), ("float", "confidence")]),
    ("vehicle_thrust_setpoint", [("float[3]", "xyz")]),
    ("vehicle_attitude_setpoint", [("float", "roll_body")]),
    ("vehicle_gps_position", [("int32_t", "lat"), ("int32_t", "lon"), ("int32_t", "alt"), ("float", "vel_m_s"),
                              ("float", "cog_rad"), ("uint8_t", "fix_type")]),
    ("vehicle_global_position", [("double", "lat"), ("double", "lon"), ("float", "alt")]),
    ("vehicle_local_position", [("float", "vx"), ("float", "vy"), ("float", "vz")]),
    ("wind", [("float", "windspeed_north"), ("float", "windspeed_east")]),
    ("sensor_combined", [("float[3]", "gyro_rad"), ("float[3]", "accelerometer_m_s2")]),
    ("vehicle_air_data", [("float", "baro_alt_meter"), ("float", "baro_temp_celcius"), ("float", "baro_pressure_pa")]),
    ("differential_pressure", [("float", "differential_pressure_pa"), ("float", "temperature")]),
    ("rpm", [("float", "indicated_frequency_rpm"), ("float", "estimated_accurancy_rpm")]),
    ("airflow_aoa", [("float", "aoa_rad"), ("bool", "valid")]),
    ("airflow_slip", [("float", "slip_rad"), ("bool", "valid")]),
    ("actuator_outputs", [("uint32_t", "noutputs"), (f"float[{CHANNELS}]", "output")]),
]


def _quats(msgs: list[Any]) -> deque[tuple[float, float, float, float]]:
    """(w, x, y, z) of every ATTITUDE's ZYX Euler angles (PX4's vehicle_attitude.q, body -> NED), in order."""
    from scipy.spatial.transform import Rotation

    att = [(m.yaw, m.pitch, m.roll) for m in msgs if m.get_type() == "ATTITUDE"]
    if not att:
        return deque()
    q = Rotation.from_euler("ZYX", att).as_quat()  # x, y, z, w
    return deque((float(w), float(x), float(y), float(z)) for x, y, z, w in q.tolist())


class _Converter:
    """MAVLink messages of one aircraft -> DataFlash (``df``) or ULog (``ul``) records."""

    def __init__(self, kind: str, start_boot_s: float, airspeed_kind: str, sysid: int,
                 params: dict[str, float] | None = None, banner: str | None = None) -> None:
        self.kind = kind
        self.tas = airspeed_kind == "TAS"
        self.offset: float | None = None
        self.alt = 0.0
        self.press_diff = 0.0
        self.temp_c = 15.0
        self.thr = 0.0
        self.roll_cmd = NAN
        self.unix = 0.0  # the record time of the message being converted (GPS week and ms)
        self.quats: deque[tuple[float, float, float, float]] = deque()  # the ATTITUDEs', in order (ULog)
        self.thin = Decimator({"CTUN": CTUN_HZ, "vehicle_thrust_setpoint": THRUST_SETPOINT_HZ})
        if kind == "dataflash":
            self.df = DataFlashWriter()
            for unit_id, label in _DF_UNITS.items():
                self.df.write("UNIT", 0, ord(unit_id), label)
            for mult_id, mult in _DF_MULTS.items():
                self.df.write("MULT", 0, ord(mult_id), mult)
            for name, fmt, cols, units, mults in _DF_FORMATS:
                self.df.add_format(name, fmt, cols, units, mults)
            us = start_boot_s * 1e6
            self.df.write("MSG", us, banner or "ArduPlane V4.5.7 (simulated)")
            for pname, value in {"SYSID_THISMAV": sysid, "ARSPD_RATIO": 2.0, **(params or {})}.items():
                self.df.write("PARM", us, pname, value)
        else:
            self.ul = ULogWriter(int(round(start_boot_s * 1e6)))
            self.ul.info("sys_name", "PX4")
            self.ul.info("ver_sw_release", "v1.13.3 (simulated)")
            for pname, value in {"MAV_SYS_ID": int(sysid), "MAV_TYPE": int(mavlink2.MAV_TYPE_FIXED_WING),
                                 **(params or {})}.items():
                self.ul.param(pname, value)
            for topic, fields in _ULOG_TOPICS:
                self.ul.add_topic(topic, fields)

    def boot(self, msg: Any, recv_t: float) -> float | None:
        bt = boot_time(msg)
        if bt is not None:
            self.offset = recv_t - bt
            return bt
        return None if self.offset is None else recv_t - self.offset

    def airspeed(self, v: float) -> tuple[float, float]:
        """(IAS, TAS) of the message's airspeed (the profile says which it is)."""
        rho = isa_density(self.alt)
        return (ias_from_tas(v, rho), v) if self.tas else (v, tas_from_ias(v, rho))

    def add(self, msg: Any, recv_t: float) -> None:
        t = msg.get_type()
        b = self.boot(msg, recv_t)
        if b is None:
            return
        us = b * 1e6
        self.unix = recv_t
        if t == "GLOBAL_POSITION_INT":
            self.alt = msg.alt * 1e-3
        elif t == "SCALED_PRESSURE":
            self.press_diff, self.temp_c = msg.press_diff * 100.0, msg.temperature * 0.01
        (self._df if self.kind == "dataflash" else self._ul)(t, msg, us)

    def _df(self, t: str, m: Any, us: float) -> None:
        w = self.df.write
        if t == "ATTITUDE":
            w("ATT", us, *(math.degrees(x) for x in (m.roll, m.pitch, m.yaw % (2 * math.pi))))
            w("RATE", us, *(math.degrees(x) for x in (m.rollspeed, m.pitchspeed, m.yawspeed)))
        elif t == "VFR_HUD":
            w("ARSP", us, 0, self.airspeed(m.airspeed)[0], self.press_diff, self.temp_c)
            if self.thin.keep("CTUN", us * 1e-6):
                w("CTUN", us, NAN, float(m.throttle))
        elif t == "NAV_CONTROLLER_OUTPUT":
            w("CTUN", us, m.nav_roll, NAN)
        elif t == "GPS_RAW_INT":
            gps_s = self.unix - GPS_EPOCH_UNIX + LEAP_SECONDS
            week, tow = divmod(gps_s, 7 * 86400)
            w("GPS", us, 0, m.fix_type, int(tow * 1000), int(week), m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3,
              m.vel * 0.01, m.cog * 0.01, 0.0)
        elif t == "GLOBAL_POSITION_INT":
            w("POS", us, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, m.relative_alt * 1e-3)
            w("XKF1", us, 0, m.vx * 0.01, m.vy * 0.01, m.vz * 0.01)
        elif t == "WIND":
            to = math.radians(m.direction + 180.0)
            w("XKF2", us, 0, m.speed * math.cos(to), m.speed * math.sin(to))
        elif t == "HIGHRES_IMU":
            w("IMU", us, 0, m.xgyro, m.ygyro, m.zgyro, m.xacc, m.yacc, m.zacc)
        elif t == "SCALED_PRESSURE":
            w("BARO", us, 0, self.alt, m.press_abs * 100.0, m.temperature * 0.01)
        elif t == "RPM":
            w("RPM", us, m.rpm1, 0.0)
        elif t == "AOA_SSA":
            w("AOA", us, m.AOA, m.SSA)
        elif t == "SERVO_OUTPUT_RAW":
            w("RCOU", us, *(getattr(m, f"servo{i}_raw") for i in range(1, CHANNELS + 1)))

    def _ul(self, t: str, m: Any, us: float) -> None:
        w = self.ul.write
        if t == "ATTITUDE":
            w("vehicle_attitude", us, *self.quats.popleft())
            w("vehicle_angular_velocity", us, m.rollspeed, m.pitchspeed, m.yawspeed)
        elif t == "VFR_HUD":
            w("airspeed", us, *self.airspeed(m.airspeed), self.temp_c, 1.0)
            if self.thin.keep("vehicle_thrust_setpoint", us * 1e-6):
                w("vehicle_thrust_setpoint", us, m.throttle * 0.01, 0.0, 0.0)
        elif t == "NAV_CONTROLLER_OUTPUT":
            w("vehicle_attitude_setpoint", us, math.radians(m.nav_roll))
        elif t == "GPS_RAW_INT":
            w("vehicle_gps_position", us, m.lat, m.lon, m.alt, m.vel * 0.01, math.radians(m.cog * 0.01), m.fix_type)
        elif t == "GLOBAL_POSITION_INT":
            w("vehicle_global_position", us, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3)
            w("vehicle_local_position", us, m.vx * 0.01, m.vy * 0.01, m.vz * 0.01)
        elif t == "WIND":
            to = math.radians(m.direction + 180.0)
            w("wind", us, m.speed * math.cos(to), m.speed * math.sin(to))
        elif t == "HIGHRES_IMU":
            w("sensor_combined", us, m.xgyro, m.ygyro, m.zgyro, m.xacc, m.yacc, m.zacc)
        elif t == "SCALED_PRESSURE":
            w("vehicle_air_data", us, self.alt, m.temperature * 0.01, m.press_abs * 100.0)
            w("differential_pressure", us, m.press_diff * 100.0, m.temperature * 0.01)
        elif t == "RPM":
            w("rpm", us, m.rpm1, 0.0)
        elif t == "AOA_SSA":
            w("airflow_aoa", us, math.radians(m.AOA), True)
            w("airflow_slip", us, math.radians(m.SSA), True)
        elif t == "SERVO_OUTPUT_RAW":
            w("actuator_outputs", us, CHANNELS, *(float(getattr(m, f"servo{i}_raw")) for i in range(1, CHANNELS + 1)))

    def getvalue(self) -> bytes:
        return bytes(self.df.out) if self.kind == "dataflash" else self.ul.getvalue()


def tlog_to_onboard(tlog: str | Path, out: str | Path, kind: str, sysid: int = 1, airspeed_kind: str = "IAS",
                    params: dict[str, float] | None = None, banner: str | None = None,
                    until_s: float | None = None) -> Path:
    """Write aircraft ``sysid``'s messages of a (simulated, clean) tlog as an onboard log of ``kind``
    ("dataflash" or "ulog"); the log starts at the boot time of the tlog's first record and ends
    ``until_s`` after it (None: with the tlog). ``params`` are logged besides the system id (and
    MAV_TYPE = fixed wing in a ULog), ``banner`` replaces the DataFlash firmware message
    ("ArduPlane V4.5.7 (simulated)")."""
    parser = mavlink2.MAVLink(None)
    recs = tlog_records(tlog)
    if until_s is not None and recs:
        recs = [(t, f) for t, f in recs if t - recs[0][0] <= until_s]
    msgs = [(t, parser.decode(bytearray(f))) for t, f in recs]
    msgs = [(t, m) for t, m in msgs if m.get_srcSystem() == sysid]
    first_t = msgs[0][0] if msgs else 0.0
    first_timed = next(((t, bt) for t, m in msgs if (bt := boot_time(m)) is not None), (first_t, 0.0))
    conv = _Converter(kind, first_timed[1] - (first_timed[0] - first_t), airspeed_kind, sysid, params, banner)
    if kind == "ulog":
        conv.quats = _quats([m for t, m in msgs if t >= first_timed[0]])
    for t, m in msgs:
        conv.add(m, t)
    out = Path(out)
    out.write_bytes(conv.getvalue())
    return out
