"""MAVLink message -> SI signals, once, in one place (DESIGN.md telemetry contract).

``Decoder`` is built per aircraft from the profile's ``TelemetryMap``. Its
``decode(msg, recv_t)`` returns ``(t, updates)``: the sample time on the
aircraft's boot-clock time base and a list of ``(signal, value)`` in SI units.

Time: which field of which message is the boot clock, and how one aircraft's
clock survives wild timestamps, receive-clock steps and reboots, is
``telemetry.clock`` (its table). A message without a boot clock gets
``recv_t - offset``. Every signal of one aircraft is therefore on one clock.

Sources: each signal lists its sources in order of preference; a less
preferred source is used only while the preferred ones have been silent for
``FALLBACK_S``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from ..atmosphere import airspeed_from_dp, isa_density
from ..units import DEG2RAD
from .clock import DROP, OK, BootClock, boot_time
from .mapping import ServoMap, TelemetryMap

FALLBACK_S = 2.0
G0 = 9.80665

Updates = list[tuple[str, float]]


class Decoder:
    """Per-aircraft decoder (it keeps the boot-clock offset and source choice)."""

    def __init__(self, tm: TelemetryMap) -> None:
        self.tm = tm
        self.clock = BootClock()
        self._src_prio: dict[str, int] = {}
        self._src_seen: dict[tuple[str, int], float] = {}
        self.handlers: dict[str, Callable[[Any, float], Updates]] = {}
        self._build()

    # ------------------------------------------------------------------ time
    def sample_time(self, msg: Any, recv_t: float) -> tuple[float | None, bool, str]:
        """(boot-clock time or None to drop, whether the message carried it, the clock's verdict)."""
        bt = boot_time(msg)
        clock = self.clock
        if bt is None:
            return clock.untimed(recv_t, msg.get_type()), False, OK
        verdict = clock.timed(msg.get_type(), bt, recv_t)
        return (None if verdict == DROP else bt), True, verdict

    def reset_sources(self) -> None:
        self._src_seen.clear()

    # --------------------------------------------------------------- sources
    def _choose(self, signal: str, prio: int, t: float) -> bool:
        """Whether source number ``prio`` may feed ``signal`` at time ``t``."""
        seen = self._src_seen
        seen[(signal, prio)] = t
        for better in range(prio):
            ts = seen.get((signal, better))
            if ts is not None and t - ts <= FALLBACK_S:
                return False
        self._src_prio[signal] = prio
        return True

    def active_source(self, signal: str) -> int | None:
        return self._src_prio.get(signal)

    # -------------------------------------------------------------- handlers
    def _build(self) -> None:
        tm = self.tm
        h: dict[str, list[Callable[[Any, float], Updates]]] = {}

        def add(msg_type: str, fn: Callable[[Any, float], Updates]) -> None:
            h.setdefault(msg_type, []).append(fn)

        add("ATTITUDE", lambda m, t: [
            ("roll", m.roll), ("pitch", m.pitch), ("yaw", m.yaw),
            ("p", m.rollspeed), ("q", m.pitchspeed), ("r", m.yawspeed),
        ])
        add("NAV_CONTROLLER_OUTPUT", lambda m, t: [("roll_cmd", m.nav_roll * DEG2RAD)])
        add("WIND", lambda m, t: [
            ("wind_speed", m.speed), ("wind_dir_to", ((m.direction + 180.0) % 360.0) * DEG2RAD),
        ])
        add("SCALED_PRESSURE", lambda m, t: [
            ("press_abs", m.press_abs * 100.0), ("temperature", m.temperature * 0.01 + 273.15),
            ("press_diff", m.press_diff * 100.0),
        ])
        add("AOA_SSA", lambda m, t: [("aoa", m.AOA * DEG2RAD), ("ssa", m.SSA * DEG2RAD)])

        # airspeed
        for prio, src in enumerate(tm.airspeed):
            add(*self._airspeed_source(src, prio))
        # ground velocity
        for prio, src in enumerate(tm.groundspeed):
            if src == "GPS_RAW_INT":
                add("GPS_RAW_INT", self._gps_raw(prio))
            elif src == "GLOBAL_POSITION_INT":
                add("GLOBAL_POSITION_INT", self._gpi_vel(prio))
            else:
                raise ValueError(f"telemetry.groundspeed: unknown source {src!r}")
        if "GLOBAL_POSITION_INT" not in tm.groundspeed:
            add("GLOBAL_POSITION_INT", lambda m, t: [
                ("vn", m.vx * 0.01), ("ve", m.vy * 0.01), ("vd", m.vz * 0.01)])
        # altitude (and ISA density from it)
        for prio, src in enumerate(tm.altitude):
            add(*self._alt_source(src, prio))
        # IMU
        for prio, src in enumerate(tm.imu):
            add(src, self._imu(src, prio))
        # engine speed
        for prio, src in enumerate(tm.engine_speed):
            add(*self._rpm_source(src, prio))
        for prio, src in enumerate(tm.throttle):
            msg, _, fld = src.partition(".")
            if src != "VFR_HUD.throttle":
                raise ValueError(f"telemetry.throttle: unknown source {src!r}")
            add("VFR_HUD", self._gated("throttle", prio, lambda m: m.throttle * 0.01))
        servo: list[tuple[str, ServoMap, float]] = []
        if tm.elevon_left:
            servo.append(("elevon_left", tm.elevon_left, DEG2RAD))
        if tm.elevon_right:
            servo.append(("elevon_right", tm.elevon_right, DEG2RAD))
        if tm.throttle_servo:
            servo.append(("throttle", tm.throttle_servo, 0.01))
        if servo:
            add("SERVO_OUTPUT_RAW", _servo_handler(servo))

        self.handlers = {k: _chain(v) for k, v in h.items()}

    def _gated(self, signal: str, prio: int, fn: Callable[[Any], float]) -> Callable[[Any, float], Updates]:
        choose = self._choose

        def handler(m: Any, t: float) -> Updates:
            return [(signal, fn(m))] if choose(signal, prio, t) else []

        return handler

    def _gated_if(self, signal: str, prio: int, accept: Callable[[Any], bool],
                  fn: Callable[[Any], float]) -> Callable[[Any, float], Updates]:
        choose = self._choose

        def handler(m: Any, t: float) -> Updates:
            return [(signal, fn(m))] if accept(m) and choose(signal, prio, t) else []

        return handler

    def _airspeed_source(self, src: str, prio: int) -> tuple[str, Callable[[Any, float], Updates]]:
        if src == "VFR_HUD.airspeed":
            return "VFR_HUD", self._gated("airspeed", prio, lambda m: m.airspeed)
        if src == "AIRSPEED.airspeed":
            return "AIRSPEED", self._gated("airspeed", prio, lambda m: m.airspeed)
        msg, _, fld = src.partition(".")
        if msg in ("SCALED_PRESSURE", "SCALED_PRESSURE2", "SCALED_PRESSURE3") and fld == "press_diff":
            # indicated airspeed from dynamic pressure at sea-level density (ArduPilot sends the
            # first pitot's differential pressure in SCALED_PRESSURE, the second's in SCALED_PRESSURE2)
            return msg, self._gated("airspeed", prio, lambda m: airspeed_from_dp(m.press_diff * 100.0))
        raise ValueError(f"telemetry.airspeed: unknown source {src!r}")

    def _gps_raw(self, prio: int) -> Callable[[Any, float], Updates]:
        choose = self._choose

        def handler(m: Any, t: float) -> Updates:
            if m.vel == 65535 or m.cog == 65535 or m.fix_type < 3:
                return []
            if not choose("groundspeed", prio, t):
                return []
            return [("groundspeed", m.vel * 0.01), ("course", m.cog * 0.01 * DEG2RAD), ("lat", m.lat * 1e-7),
                    ("lon", m.lon * 1e-7)]

        return handler

    def _gpi_vel(self, prio: int) -> Callable[[Any, float], Updates]:
        choose = self._choose

        def handler(m: Any, t: float) -> Updates:
            vn, ve, vd = m.vx * 0.01, m.vy * 0.01, m.vz * 0.01
            out = [("vn", vn), ("ve", ve), ("vd", vd)]
            if choose("groundspeed", prio, t):
                out.append(("groundspeed", math.hypot(vn, ve)))
                out.append(("course", math.atan2(ve, vn) % (2 * math.pi)))
                if m.lat or m.lon:
                    out.append(("lat", m.lat * 1e-7))
                    out.append(("lon", m.lon * 1e-7))
            return out

        return handler

    def _alt_source(self, src: str, prio: int) -> tuple[str, Callable[[Any, float], Updates]]:
        msg, _, fld = src.partition(".")
        scale = {"GLOBAL_POSITION_INT.alt": 1e-3, "GPS_RAW_INT.alt": 1e-3, "VFR_HUD.alt": 1.0}.get(src)
        if scale is None:
            raise ValueError(f"telemetry.altitude: unknown source {src!r}")
        choose = self._choose

        def handler(m: Any, t: float) -> Updates:
            if not choose("alt", prio, t):
                return []
            alt = getattr(m, fld) * scale
            return [("alt", alt), ("rho", isa_density(alt))]

        return msg, handler

    def _imu(self, src: str, prio: int) -> Callable[[Any, float], Updates]:
        choose = self._choose
        if src == "HIGHRES_IMU":
            def fn(m: Any) -> Updates:
                return [("ax", m.xacc), ("ay", m.yacc), ("az", m.zacc),
                        ("gyro_x", m.xgyro), ("gyro_y", m.ygyro), ("gyro_z", m.zgyro)]
        elif src.startswith("SCALED_IMU"):
            k = G0 * 1e-3

            def fn(m: Any) -> Updates:
                return [("ax", m.xacc * k), ("ay", m.yacc * k), ("az", m.zacc * k),
                        ("gyro_x", m.xgyro * 1e-3), ("gyro_y", m.ygyro * 1e-3),
                        ("gyro_z", m.zgyro * 1e-3)]
        elif src == "RAW_IMU":
            k = self.tm.raw_imu_acc_scale

            def fn(m: Any) -> Updates:
                return [("ax", m.xacc * k), ("ay", m.yacc * k), ("az", m.zacc * k)]
        else:
            raise ValueError(f"telemetry.imu: unknown source {src!r}")

        def handler(m: Any, t: float) -> Updates:
            return fn(m) if choose("ax", prio, t) else []

        return handler

    def _rpm_source(self, src: str, prio: int) -> tuple[str, Callable[[Any, float], Updates]]:
        if src == "RPM.rpm1":  # (ArduPilot sends -1 for an unhealthy sensor: rejected by range)
            return "RPM", self._gated("engine_speed", prio, lambda m: m.rpm1 / 60.0)
        if src == "EFI_STATUS.rpm":
            return "EFI_STATUS", self._gated("engine_speed", prio, lambda m: m.rpm / 60.0)
        esc = self.tm.engine_esc_index
        if src in ("ESC_TELEMETRY_1_TO_4.rpm", "ESC_TELEMETRY_5_TO_8.rpm"):
            first = 0 if src.startswith("ESC_TELEMETRY_1_TO_4") else 4
            if not first <= esc < first + 4:
                raise ValueError(f"telemetry.engine_speed: {src} carries ESCs {first}-{first + 3}, "
                                 f"engine_esc_index is {esc}")
            i = esc - first
            return src.partition(".")[0], self._gated("engine_speed", prio, lambda m: m.rpm[i] / 60.0)
        if src == "RAW_RPM.frequency":  # (common #339: one message per sensor, ``index``)
            return "RAW_RPM", self._gated_if("engine_speed", prio, lambda m: m.index == esc,
                                             lambda m: m.frequency / 60.0)
        raise ValueError(f"telemetry.engine_speed: unknown source {src!r}")

    # ---------------------------------------------------------------- decode
    def decode(self, msg: Any, recv_t: float) -> tuple[float, Updates, bool] | None:
        """``(t, updates, timed)`` for a contract message, ``None`` for any other or for a sample
        the clock drops (see ``telemetry.clock``)."""
        handler = self.handlers.get(msg.get_type())
        if handler is None:
            return None
        t, timed, _ = self.sample_time(msg, recv_t)
        if t is None:
            return None
        return t, handler(msg, t), timed


_FIXED_SOURCE = {
    **dict.fromkeys(("roll", "pitch", "yaw", "p", "q", "r"), "ATTITUDE"),
    **dict.fromkeys(("aoa", "ssa"), "AOA_SSA"),
    **dict.fromkeys(("elevon_left", "elevon_right"), "SERVO_OUTPUT_RAW"),
    **dict.fromkeys(("vn", "ve", "vd"), "GLOBAL_POSITION_INT"),
    **dict.fromkeys(("press_abs", "temperature", "press_diff"), "SCALED_PRESSURE"),
    **dict.fromkeys(("wind_speed", "wind_dir_to"), "WIND"),
    "roll_cmd": "NAV_CONTROLLER_OUTPUT",
}


def preferred_message(tm: TelemetryMap, signal: str) -> str | None:
    """The MAVLink message that feeds ``signal`` first under ``tm`` (what to ask the autopilot for)."""
    lists = {"airspeed": tm.airspeed, "groundspeed": tm.groundspeed, "course": tm.groundspeed,
             "lat": tm.groundspeed, "lon": tm.groundspeed, "alt": tm.altitude, "rho": tm.altitude,
             "engine_speed": tm.engine_speed, "throttle": tm.throttle,
             **dict.fromkeys(("ax", "ay", "az", "gyro_x", "gyro_y", "gyro_z"), tm.imu)}
    src = lists.get(signal)
    if src:
        return src[0].partition(".")[0]
    if signal == "throttle" and tm.throttle_servo:
        return "SERVO_OUTPUT_RAW"
    return _FIXED_SOURCE.get(signal)


def _chain(fns: list[Callable[[Any, float], Updates]]) -> Callable[[Any, float], Updates]:
    if len(fns) == 1:
        return fns[0]

    def handler(m: Any, t: float) -> Updates:
        out: Updates = []
        for f in fns:
            out.extend(f(m, t))
        return out

    return handler


def _servo_handler(maps: list[tuple[str, ServoMap, float]]) -> Callable[[Any, float], Updates]:
    prepared = [(sig, f"servo{sm.channel}_raw", sm.trim_us, sm.sign / sm.us_per_deg * k)
                for sig, sm, k in maps]

    def handler(m: Any, t: float) -> Updates:
        out: Updates = []
        for sig, fld, trim, gain in prepared:
            pwm = getattr(m, fld)
            if pwm == 0 or pwm == 65535:  # channel not output
                continue
            out.append((sig, (pwm - trim) * gain))
        return out

    return handler
