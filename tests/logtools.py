"""Test helpers that read a log the way the pipelines see it."""

from __future__ import annotations

from pathlib import Path

from groundfdi.profile import load_profile
from groundfdi.sim.onboard_logs import ULogWriter
from groundfdi.telemetry.decode import Decoder
from groundfdi.telemetry.tlog import read_source, rewrite_tlog, tlog_records  # noqa: F401 (re-exported)


def decoded_signals(log: str | Path, profile: str) -> dict[str, tuple[list[float], list[float]]]:
    """Every SI value the project Decoder makes of ``log``: signal -> (boot times, values)."""
    dec = Decoder(load_profile(profile).telemetry)
    got: dict[str, tuple[list[float], list[float]]] = {}
    for recv_t, msg in read_source(log):
        r = dec.decode(msg, recv_t)
        if r is None:
            continue
        tb, updates, _ = r
        for k, v in updates:
            ts, vs = got.setdefault(k, ([], []))
            ts.append(tb)
            vs.append(v)
    return got



def fixed_wing_ulog() -> ULogWriter:
    """A ULog writer with the topics a fixed wing's health needs: attitude, airspeed, GPS, IMU."""
    w = ULogWriter(1_000_000)
    w.add_topic("vehicle_attitude", [("float[4]", "q")])
    w.add_topic("airspeed", [("float", "indicated_airspeed_m_s"), ("float", "true_airspeed_m_s")])
    w.add_topic("vehicle_gps_position", [("int32_t", "lat"), ("int32_t", "lon"), ("int32_t", "alt"),
                                         ("float", "vel_m_s"), ("float", "cog_rad"), ("uint8_t", "fix_type")])
    w.add_topic("sensor_combined", [("float[3]", "gyro_rad"), ("float[3]", "accelerometer_m_s2")])
    return w
