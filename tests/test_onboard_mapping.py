"""The two onboard mapping tables against the autopilots' own definitions (docs/telemetry.md
"Checked against"): records written with ArduPilot's real formats (LogStructure.h, ArduPlane/Log.cpp)
and PX4's field names (msg/*.msg) give the SI signals."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from groundfdi.signals import SIGNALS
from groundfdi.sim.onboard_logs import DataFlashWriter, ULogWriter
from groundfdi.telemetry.mapping import TelemetryMap
from groundfdi.telemetry.onboard import open_onboard

WHOLE = dict.fromkeys(SIGNALS, 1000.0)


def signals(path: Path, kind: str) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for _t, _src, updates in open_onboard(path, kind, lambda _log: (TelemetryMap(), WHOLE)).samples:
        for s, v in updates:
            out.setdefault(s, []).append(v)
    return out


def test_ardupilot_formats_and_multipliers(tmp_path):
    """GPS (AP_GPS/LogStructure.h: Lat/Lng ``L`` 1e-7 deg, Alt ``e`` cm, Spd m/s, GCrs deg), ATT
    (AP_AHRS: deg), ARSP (AP_Logger: Temp ``c`` cdegC), BARO, IMU, RPM (AP_RPM: I, RPM), CTUN
    (ArduPlane 4.x: NavRoll ``c`` cdeg, ThO %)."""
    w = DataFlashWriter()
    w.add_format("GPS", "QBBIHBcLLeffffB", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U")
    w.add_format("ATT", "QffffffB", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF")
    w.add_format("ARSP", "QBffcffBBffB", "TimeUS,I,Airspeed,DiffPress,Temp,RawPress,Offset,U,H,Hp,TR,Pri")
    w.add_format("BARO", "QBffcfIffB", "TimeUS,I,Alt,Press,Temp,CRt,SMS,Offset,GndTemp,Health")
    w.add_format("RPM", "QBffB", "TimeUS,I,RPM,Qual,H")
    w.add_format("CTUN", "QccccffffBffi", "TimeUS,NavRoll,Roll,NavPitch,Pitch,ThO,RdO,ThD,As,AsT,SAs,E2T,GU")
    for i in range(5):
        us = 1e6 + i * 1e5
        w.write("GPS", us, 0, 3, 100, 2300, 12, 0.8, 47.3977419, 8.5455938, 488.17, 23.5, 271.5, -0.4, 0.0, 1)
        w.write("ATT", us, 0.0, -12.5, 0.0, 4.25, 0.0, 359.0, 3)
        w.write("ARSP", us, 0, 21.3, 270.0, 17.25, 271.0, 1.0, 1, 1, 1.0, 0.1, 1)
        w.write("BARO", us, 0, 480.0, 95460.0, 18.5, 0.1, 0, 0.0, 15.0, 1)
        w.write("RPM", us, 0, 5400.0, 1.0, 1)
        w.write("CTUN", us, 15.5, 0.0, 0.0, 0.0, 62.0, 0.0, 60.0, 21.0, 1, 21.0, 1.02, 0)
    p = tmp_path / "ap.bin"
    p.write_bytes(bytes(w.out))
    got = signals(p, "dataflash")
    assert got["lat"][0] == pytest.approx(47.3977419, abs=1e-7) and got["lon"][0] == pytest.approx(8.5455938, abs=1e-7)
    assert got["alt"][0] == pytest.approx(488.17, abs=0.01) and got["groundspeed"][0] == pytest.approx(23.5)
    assert got["course"][0] == pytest.approx(math.radians(271.5), abs=1e-6)
    assert got["roll"][0] == pytest.approx(math.radians(-12.5), abs=1e-6)
    assert got["pitch"][0] == pytest.approx(math.radians(4.25), abs=1e-6)
    assert got["yaw"][0] == pytest.approx(math.radians(359.0), abs=1e-6)
    assert got["airspeed"][0] == pytest.approx(21.3, abs=1e-5) and got["press_diff"][0] == pytest.approx(270.0)
    assert got["press_abs"][0] == pytest.approx(95460.0) and got["temperature"][0] == pytest.approx(291.65)
    assert got["engine_speed"][0] == pytest.approx(90.0)
    assert got["roll_cmd"][0] == pytest.approx(math.radians(15.5), abs=1e-6)
    assert got["throttle"][0] == pytest.approx(0.62)


def test_ardupilot_older_ctun_throttle_and_body_rates_without_rate(tmp_path):
    """ArduPlane before 4.1 logs CTUN.ThrOut (int16 %); RATE is not logged in fixed-wing modes
    (AC_AttitudeControl/LogStructure.h), so p, q, r come from IMU's gyro (rad/s) unless RATE is there."""
    w = DataFlashWriter()
    w.add_format("CTUN", "Qcccchhf", "TimeUS,NavRoll,Roll,NavPitch,Pitch,ThrOut,RdrOut,AccY")
    w.add_format("IMU", "QBffffffIIfBBHH", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz")
    for i in range(5):
        us = 1e6 + i * 2e4
        w.write("CTUN", us, 0.0, 0.0, 0.0, 0.0, 47, 0, 0.0)
        w.write("IMU", us, 0, 0.11, -0.02, 0.05, 0.3, 0.0, -9.7, 0, 0, 40.0, 1, 1, 1000, 1000)
    p = tmp_path / "old.bin"
    p.write_bytes(bytes(w.out))
    got = signals(p, "dataflash")
    assert got["throttle"] == pytest.approx([0.47] * 5)
    assert got["p"] == pytest.approx([0.11] * 5) and got["q"] == pytest.approx([-0.02] * 5)
    assert got["r"] == pytest.approx([0.05] * 5) and got["az"] == pytest.approx([-9.7] * 5)
    # with RATE (deg/s) in the log, RATE feeds the body rates
    w.add_format("RATE", "Qfffffffffffff", "TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut,ADes,A,AOut,AOutSlew")
    for i in range(5, 10):
        us = 1e6 + i * 2e4
        w.write("RATE", us, 0.0, 10.0, 0.0, 0.0, -2.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        w.write("IMU", us, 0, 0.11, -0.02, 0.05, 0.3, 0.0, -9.7, 0, 0, 40.0, 1, 1, 1000, 1000)
    p.write_bytes(bytes(w.out))
    got = signals(p, "dataflash")
    assert got["p"][:5] == pytest.approx([0.11] * 5)
    assert got["p"][5:] == pytest.approx([math.radians(10.0)] * 5)


def test_px4_fields(tmp_path):
    """msg/SensorGps.msg: cog_rad -pi..pi (the course is 0..2 pi, as GPS_RAW_INT's cog);
    msg/VehicleAirData.msg: ambient_temperature (degC) in newer releases; msg/AirspeedValidated.msg:
    calibrated_airspeed_m_s; msg/DifferentialPressure.msg: differential_pressure_pa."""
    w = ULogWriter(1_000_000)
    w.add_topic("sensor_gps", [("double", "latitude_deg"), ("double", "longitude_deg"), ("double", "altitude_msl_m"),
                               ("float", "vel_m_s"), ("float", "cog_rad"), ("uint8_t", "fix_type")])
    w.add_topic("vehicle_air_data", [("float", "baro_alt_meter"), ("float", "baro_pressure_pa"),
                                     ("float", "ambient_temperature"), ("float", "rho")])
    w.add_topic("airspeed_validated", [("float", "indicated_airspeed_m_s"), ("float", "calibrated_airspeed_m_s"),
                                       ("float", "true_airspeed_m_s")])
    w.add_topic("differential_pressure", [("float", "differential_pressure_pa"), ("float", "temperature")])
    for i in range(5):
        us = 1e6 + i * 1e5
        w.write("sensor_gps", us, 47.1, 8.2, 512.5, 21.0, -math.pi / 2, 3)
        w.write("vehicle_air_data", us, 505.0, 95000.0, 11.5, 1.16)
        w.write("airspeed_validated", us, 20.0, 20.4, 21.0)
        w.write("differential_pressure", us, 250.0, 11.0)
    p = tmp_path / "px4.ulg"
    p.write_bytes(w.getvalue())
    got = signals(p, "ulog")
    assert got["course"][0] == pytest.approx(1.5 * math.pi)
    assert got["temperature"][0] == pytest.approx(284.65) and got["press_abs"][0] == pytest.approx(95000.0)
    assert got["press_diff"][0] == pytest.approx(250.0)
    assert got["airspeed"][0] == pytest.approx(20.4)  # airspeed_validated: the calibrated field
