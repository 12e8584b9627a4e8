"""SI -> MavEmitter -> bytes -> pymavlink -> Decoder gives the SI values back.

Each contract message is checked for its unit conversion (deg -> rad, cm/s,
mm, mG, hPa, cdegC, RPM -> rev/s, PWM map with its sign, WIND's "from"
direction -> "towards"), for its time (boot clock where the message has
one, never a unix ``time_usec``), and the airspeed sources for their
fallback order.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from groundfdi.atmosphere import airspeed_from_dp, isa_density
from groundfdi.profile import ServoMap, TelemetryMap
from groundfdi.telemetry.clock import UNTIMED_SLACK_S
from groundfdi.telemetry.decode import FALLBACK_S, Decoder
from groundfdi.telemetry.encode import MavEmitter, servo_pwm

G0 = 9.80665
RECV0 = 1_800_000_000.0
LEFT = ServoMap(channel=1, trim_us=1500.0, us_per_deg=10.0, sign=1)
RIGHT = ServoMap(channel=2, trim_us=1520.0, us_per_deg=8.0, sign=-1)


class Wire:
    """Emits through a real MavEmitter and decodes the bytes with a fresh pymavlink parser."""

    def __init__(self, sysid: int = 1, mavlink1: bool = False) -> None:
        self.frames: list[bytes] = []
        self.em = MavEmitter(lambda t, data: self.frames.append(data), sysid=sysid, mavlink1=mavlink1)
        self.parser = mavlink2.MAVLink(None)

    def __getattr__(self, name: str) -> Any:
        fn = getattr(self.em, name)

        def call(*args: Any, **kw: Any) -> Any:
            fn(RECV0, *args, **kw)
            return self.parser.decode(bytearray(self.frames[-1]))

        return call


def updates(dec: Decoder, msg: Any, recv_t: float = RECV0) -> tuple[float, dict[str, float], bool]:
    out = dec.decode(msg, recv_t)
    assert out is not None, msg.get_type()
    t, ups, timed = out
    return t, dict(ups), timed


def tm(**kw: Any) -> TelemetryMap:
    return TelemetryMap(**kw)


@pytest.fixture
def wire() -> Wire:
    return Wire()


def test_attitude_rad_and_time_boot_ms(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.attitude(123.456, 0.2, -0.1, 2.5, 0.3, -0.05, 0.07)
    assert m.time_boot_ms == 123456
    t, u, timed = updates(dec, m)
    assert timed and t == pytest.approx(123.456)
    for k, v in dict(roll=0.2, pitch=-0.1, yaw=2.5, p=0.3, q=-0.05, r=0.07).items():
        assert u[k] == pytest.approx(v, rel=1e-6)


def test_vfr_hud_airspeed_throttle_alt(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.vfr_hud(33.3, 35.0, 1.0, 0.47, 812.5, 0.0)
    assert m.throttle == 47  # percent on the wire
    _, u, timed = updates(dec, m)
    assert not timed
    assert u["airspeed"] == pytest.approx(33.3, rel=1e-6)
    assert u["throttle"] == pytest.approx(0.47)
    assert u["alt"] == pytest.approx(812.5)
    assert u["rho"] == pytest.approx(isa_density(812.5))


def test_gps_raw_int_cm_s_and_cdeg(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.gps_raw_int(50.0, 55.1, 12.2, 345.678, 27.43, math.radians(271.5))
    assert m.vel == 2743 and m.cog == 27150 and m.alt == 345678
    t, u, timed = updates(dec, m)
    assert not timed and t == RECV0  # GPS time (0 before a fix on ArduPilot) is never the boot clock
    assert u["groundspeed"] == pytest.approx(27.43)
    assert u["course"] == pytest.approx(math.radians(271.5))
    assert u["alt"] == pytest.approx(345.678)


def test_gps_raw_int_without_fix_gives_no_velocity(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.gps_raw_int(50.0, 55.1, 12.2, 345.0, 27.4, 1.0)
    m.fix_type = 1
    _, u, _ = updates(dec, m)
    assert "groundspeed" not in u and "course" not in u


def test_global_position_int_cm_s_and_mm(wire: Wire) -> None:
    dec = Decoder(tm(groundspeed=["GLOBAL_POSITION_INT"]))
    m = wire.global_position_int(12.5, 55.0, 12.0, 1234.567, 100.0, 3.21, -4.56, 0.78, 0.0)
    assert (m.vx, m.vy, m.vz, m.alt) == (321, -456, 78, 1234567)
    t, u, timed = updates(dec, m)
    assert timed and t == pytest.approx(12.5)
    assert (u["vn"], u["ve"], u["vd"]) == pytest.approx((3.21, -4.56, 0.78))
    assert u["alt"] == pytest.approx(1234.567)
    assert u["groundspeed"] == pytest.approx(math.hypot(3.21, 4.56))
    assert u["course"] == pytest.approx(math.atan2(-4.56, 3.21) % (2 * math.pi))


def test_highres_imu_si(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.highres_imu(77.0, 0.5, -0.25, -9.7, 0.01, -0.02, 0.03)
    t, u, timed = updates(dec, m)
    assert timed and t == pytest.approx(77.0)
    for k, v in dict(ax=0.5, ay=-0.25, az=-9.7, gyro_x=0.01, gyro_y=-0.02, gyro_z=0.03).items():
        assert u[k] == pytest.approx(v, rel=1e-6)


def test_scaled_imu_milli_g_and_mrad(wire: Wire) -> None:
    dec = Decoder(tm(imu=["SCALED_IMU"]))
    m = wire.scaled_imu(5.0, 1.0, -2.0, -G0, 0.5, -0.25, 0.125)
    assert m.zacc == -1000  # mG on the wire
    _, u, timed = updates(dec, m)
    assert timed
    assert (u["ax"], u["ay"], u["az"]) == pytest.approx((1.0, -2.0, -G0), abs=0.5e-3 * G0)
    assert (u["gyro_x"], u["gyro_y"], u["gyro_z"]) == pytest.approx((0.5, -0.25, 0.125), abs=1e-3)


def test_scaled_pressure_pa_and_kelvin(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.scaled_pressure(9.0, 95_000.0, 980.0, 280.15)
    assert m.press_abs == pytest.approx(950.0) and m.temperature == 700  # hPa, cdegC
    _, u, _ = updates(dec, m)
    assert u["press_abs"] == pytest.approx(95_000.0, rel=1e-6)
    assert u["press_diff"] == pytest.approx(980.0, rel=1e-5)
    assert u["temperature"] == pytest.approx(280.15)


def test_rpm_rev_per_s(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.rpm(95.0)
    assert m.rpm1 == pytest.approx(5700.0)
    _, u, timed = updates(dec, m)
    assert not timed
    assert u["engine_speed"] == pytest.approx(95.0)


def test_aoa_ssa_deg_to_rad(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.aoa_ssa(3.0, 0.08, -0.03)
    assert m.AOA == pytest.approx(math.degrees(0.08), rel=1e-6)
    t, u, timed = updates(dec, m)
    assert timed and t == pytest.approx(3.0)
    assert u["aoa"] == pytest.approx(0.08, rel=1e-6)
    assert u["ssa"] == pytest.approx(-0.03, rel=1e-6)


def test_nav_controller_output_deg_to_rad(wire: Wire) -> None:
    dec = Decoder(tm())
    m = wire.nav_controller_output(0.35)
    assert m.nav_roll == pytest.approx(math.degrees(0.35), rel=1e-6)
    _, u, _ = updates(dec, m)
    assert u["roll_cmd"] == pytest.approx(0.35, rel=1e-6)


@pytest.mark.parametrize("dir_to_deg", [0.0, 45.0, 180.0, 300.0])
def test_wind_from_becomes_towards(wire: Wire, dir_to_deg: float) -> None:
    dec = Decoder(tm())
    m = wire.wind(7.5, math.radians(dir_to_deg))
    assert m.direction == pytest.approx((dir_to_deg + 180.0) % 360.0)  # MAVLink: where it comes from
    _, u, _ = updates(dec, m)
    assert u["wind_speed"] == pytest.approx(7.5)
    got = u["wind_dir_to"]
    assert math.cos(got - math.radians(dir_to_deg)) == pytest.approx(1.0)
    assert 0.0 <= got < 2 * math.pi


@pytest.mark.parametrize("left,right", [(0.1, -0.2), (-0.3, 0.25), (0.0, 0.0)])
def test_servo_pwm_map_with_sign(wire: Wire, left: float, right: float) -> None:
    dec = Decoder(tm(elevon_left=LEFT, elevon_right=RIGHT))
    pwm = {1: servo_pwm(left, LEFT.trim_us, LEFT.us_per_deg, LEFT.sign),
           2: servo_pwm(right, RIGHT.trim_us, RIGHT.us_per_deg, RIGHT.sign)}
    m = wire.servo_output_raw(8.0, pwm)
    # sign -1: a positive right elevon angle is a PWM below its trim
    assert (m.servo2_raw < RIGHT.trim_us) == (right > 0) or right == 0.0
    assert m.servo1_raw == round(1500 + 10 * math.degrees(left))
    _, u, _ = updates(dec, m)
    assert u["elevon_left"] == pytest.approx(left, abs=math.radians(0.5 / LEFT.us_per_deg))
    assert u["elevon_right"] == pytest.approx(right, abs=math.radians(0.5 / RIGHT.us_per_deg))


def test_servo_channel_not_output_is_skipped(wire: Wire) -> None:
    dec = Decoder(tm(elevon_left=LEFT, elevon_right=RIGHT))
    m = wire.servo_output_raw(8.0, {1: 1600})  # channel 2 reads 0: not output
    _, u, _ = updates(dec, m)
    assert "elevon_right" not in u
    assert u["elevon_left"] == pytest.approx(math.radians(10.0))


def test_servo_time_usec_is_not_a_clock(wire: Wire) -> None:
    """SERVO_OUTPUT_RAW's 32-bit µs time wraps every 71 min: receive time is used."""
    dec = Decoder(tm(elevon_left=LEFT))
    updates(dec, wire.attitude(5000.0, 0, 0, 0, 0, 0, 0), RECV0)
    m = wire.servo_output_raw(5000.5, {1: 1500})
    assert m.time_usec != 5_000_500_000  # wrapped
    t, _, timed = updates(dec, m, RECV0 + 0.5)
    assert not timed and t == pytest.approx(5000.5)


def test_unix_time_usec_is_not_boot_time(wire: Wire) -> None:
    dec = Decoder(tm())
    updates(dec, wire.attitude(200.0, 0, 0, 0, 0, 0, 0), RECV0)
    m = wire.gps_raw_int(RECV0 + 1.0, 55.0, 12.0, 100.0, 30.0, 0.0)  # GPS time_usec as unix µs
    assert m.time_usec > 1e15
    t, u, timed = updates(dec, m, RECV0 + 1.0)
    assert not timed
    assert t == pytest.approx(201.0)  # receive time on the boot clock, not 1.8e9 s
    assert u["groundspeed"] == pytest.approx(30.0)


def test_untimed_messages_share_the_boot_clock(wire: Wire) -> None:
    dec = Decoder(tm())
    # before any timed message, receive time is all there is
    t0, _, timed0 = updates(dec, wire.vfr_hud(30.0, 30.0, 0.0, 0.5, 100.0, 0.0), RECV0)
    assert not timed0 and t0 == RECV0
    updates(dec, wire.attitude(1000.0, 0, 0, 0, 0, 0, 0), RECV0 + 1.0)
    t, _, _ = updates(dec, wire.vfr_hud(30.0, 30.0, 0.0, 0.5, 100.0, 0.0), RECV0 + 1.2)
    assert t == pytest.approx(1000.2)
    # a latency spike on one timed message barely moves the offset ...
    off = dec.clock.offset
    updates(dec, wire.attitude(1000.3, 0, 0, 0, 0, 0, 0), RECV0 + 1.8)
    assert dec.clock.offset == pytest.approx(off, abs=0.01)
    # ... (an untimed one right behind it is not stamped later than the next timed sample is due:
    # 1000.3 + the 0.3 s gap + 10 ms, not 1000.9: it may have been held up with it)
    t, _, _ = updates(dec, wire.vfr_hud(30.0, 30.0, 0.0, 0.5, 100.0, 0.0), RECV0 + 1.9)
    assert t == pytest.approx(1000.3 + 0.3 + UNTIMED_SLACK_S)
    # ... and a lower latency is followed at once
    updates(dec, wire.attitude(1001.0, 0, 0, 0, 0, 0, 0), RECV0 + 1.9)
    t, _, _ = updates(dec, wire.vfr_hud(30.0, 30.0, 0.0, 0.5, 100.0, 0.0), RECV0 + 2.0)
    assert t == pytest.approx(1001.1)


def test_mavlink1_round_trip() -> None:
    w = Wire(mavlink1=True)
    dec = Decoder(tm())
    m = w.attitude(42.0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    assert w.frames[-1][0] == 0xFE
    t, u, _ = updates(dec, m)
    assert t == pytest.approx(42.0) and u["pitch"] == pytest.approx(0.2, rel=1e-6)


def _airspeed_msg(w: Wire, v: float) -> Any:
    w.em.send(RECV0, w.em.mav.airspeed_encode(0, v, 2000, 0.0, 0))
    return w.parser.decode(bytearray(w.frames[-1]))


def test_airspeed_source_fallback(wire: Wire) -> None:
    dec = Decoder(tm())
    boot0 = 500.0
    updates(dec, wire.attitude(boot0, 0, 0, 0, 0, 0, 0), RECV0)

    def at(dt: float, msg: Any) -> float | None:
        updates(dec, wire.attitude(boot0 + dt, 0, 0, 0, 0, 0, 0), RECV0 + dt)  # the boot clock flows
        return updates(dec, msg, RECV0 + dt)[1].get("airspeed")

    hud = wire.vfr_hud(30.0, 30.0, 0.0, 0.5, 100.0, 0.0)
    asp = _airspeed_msg(wire, 35.0)
    assert at(0.1, hud) == pytest.approx(30.0)
    assert at(0.2, asp) is None  # VFR_HUD is preferred
    assert dec.active_source("airspeed") == 0
    assert at(0.1 + FALLBACK_S - 0.1, asp) is None  # not yet silent long enough
    assert at(0.1 + FALLBACK_S + 0.1, asp) == pytest.approx(35.0)  # VFR_HUD silent > 2 s
    assert dec.active_source("airspeed") == 1
    assert at(3.0, hud) == pytest.approx(30.0)  # VFR_HUD back: preferred again at once
    assert at(3.1, asp) is None
    assert dec.active_source("airspeed") == 0


def test_differential_pressure_is_the_last_airspeed_source(wire: Wire) -> None:
    dec = Decoder(tm())
    boot0 = 500.0
    updates(dec, wire.attitude(boot0, 0, 0, 0, 0, 0, 0), RECV0)
    sp = wire.scaled_pressure(boot0 + 0.5, 100_000.0, 800.0, 288.15)
    u = updates(dec, sp, RECV0 + 0.5)[1]
    assert u["airspeed"] == pytest.approx(airspeed_from_dp(800.0), rel=1e-5)  # nothing better heard
    assert u["airspeed"] == pytest.approx(math.sqrt(2 * 800.0 / 1.225), rel=1e-5)
    updates(dec, _airspeed_msg(wire, 36.0), RECV0 + 0.6)
    sp = wire.scaled_pressure(boot0 + 0.7, 100_000.0, 800.0, 288.15)
    assert "airspeed" not in updates(dec, sp, RECV0 + 0.7)[1]  # AIRSPEED is preferred over it


def test_other_messages_are_not_decoded(wire: Wire) -> None:
    dec = Decoder(tm())
    assert dec.decode(wire.heartbeat(), RECV0) is None
    assert dec.decode(wire.statustext(6, "hello"), RECV0) is None


def test_unknown_source_in_the_map_is_an_error() -> None:
    with pytest.raises(ValueError, match="telemetry.airspeed"):
        Decoder(tm(airspeed=["VFR_HUD.groundspeed"]))


def test_airspeed_from_dp_on_an_array_is_the_float_function_value_by_value():
    import numpy as np

    from groundfdi.atmosphere import airspeed_from_dp

    dp = np.concatenate([np.random.default_rng(3).uniform(-50.0, 3000.0, 2000), [np.nan, 0.0, -0.0]])
    got = airspeed_from_dp(dp, 1.1)
    assert np.array_equal(got, [airspeed_from_dp(x, 1.1) for x in dp.tolist()], equal_nan=True)
    assert got[0] == got[0] and (got[dp < 0] == 0.0).all()
