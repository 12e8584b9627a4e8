"""A small deterministic flight for framework tests (not a physics simulator).

Straight, level-ish flight at ``airspeed`` with gentle noise, every contract
message of the engine airframe at ``rate`` Hz, written through the real
MavEmitter into a real tlog. Knobs make the usual mess of real links.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from groundfdi.sim import T0_UNIX
from groundfdi.telemetry.encode import MavEmitter, TlogWriter


@dataclass
class Flight:
    duration: float = 60.0
    rate: float = 25.0
    airspeed: float = 40.0
    sysids: tuple[int, ...] = (1,)
    seed: int = 1
    freeze_airspeed_at: float | None = None  # a blocked pitot: the reading stops changing
    unfreeze_airspeed_at: float | None = None  # ... and moves again from here
    on_ground: bool = False  # ground speed 0, airspeed frozen at 0 (a sensor at rest)
    nan_airspeed_at: tuple[float, float] | None = None  # NaN airspeed in this window
    gap: tuple[float, float] | None = None  # no messages at all in this window
    reboot_at: float | None = None  # boot clock back to ~0 here
    duplicate_every: int = 0  # repeat every n-th packet
    gcs_statustext: bool = True  # a GCS (sysid 255) also on the log
    boot0: float = 100.0
    mav_type: int | None = 1  # HEARTBEAT type (MAV_TYPE_FIXED_WING); None: no HEARTBEAT at all
    extra: dict = field(default_factory=dict)


def write_flight(path: Path, f: Flight) -> Path:
    buf = io.BytesIO()
    raw = TlogWriter(buf)
    count = [0]
    last: list[tuple[float, bytes]] = []

    def sink(t: float, data: bytes) -> None:
        raw(t, data)
        count[0] += 1
        if f.duplicate_every and count[0] % f.duplicate_every == 0:
            raw(t, data)
        last[:] = [(t, data)]

    ems = {s: MavEmitter(sink, sysid=s, compid=1) for s in f.sysids}
    gcs = MavEmitter(sink, sysid=255, compid=190)
    rng = np.random.default_rng(f.seed)
    n = int(f.duration * f.rate)
    dt = 1.0 / f.rate
    boot_shift = 0.0
    for i in range(n):
        t = i * dt
        if f.gap and f.gap[0] <= t < f.gap[1]:
            continue
        if f.reboot_at is not None and t >= f.reboot_at and boot_shift == 0.0:
            boot_shift = f.boot0 + f.reboot_at - 1.0  # boot clock restarts at ~1 s
        boot = f.boot0 + t - boot_shift
        rec = T0_UNIX + t
        for k, s in enumerate(f.sysids):
            e = ems[s]
            v = 0.0 if f.on_ground else f.airspeed + 0.3 * math.sin(0.2 * t + k) + rng.normal(0, 0.2)
            if f.freeze_airspeed_at is not None and t >= f.freeze_airspeed_at and (
                    f.unfreeze_airspeed_at is None or t < f.unfreeze_airspeed_at):
                v = f.extra.setdefault(("frozen", s), v)
            if f.on_ground:
                v = 0.0
            if f.nan_airspeed_at and f.nan_airspeed_at[0] <= t < f.nan_airspeed_at[1]:
                v = math.nan
            gs = 0.0 if f.on_ground else f.airspeed + 3.0 + rng.normal(0, 0.1)
            yaw = 0.3 * t % (2 * math.pi) if not f.on_ground else 1.0
            if i % int(f.rate) == 0 and f.mav_type is not None:
                e.heartbeat(rec, mav_type=f.mav_type)
            e.attitude(rec, boot, 0.02 * math.sin(t), 0.03, yaw, 0.01, 0.0, 0.02)
            e.vfr_hud(rec, v, gs, yaw, 0.55, 120.0, 0.0)
            e.highres_imu(rec, boot, 0.1, 0.0, -9.8 + rng.normal(0, 0.05), 0.01, 0.0, 0.02)
            if i % 5 == 0:
                e.gps_raw_int(rec, boot, 55.0, 12.0, 120.0, gs, yaw)
                e.global_position_int(rec, boot, 55.0, 12.0, 120.0, 100.0, gs * math.cos(yaw),
                                      gs * math.sin(yaw), 0.0, yaw)
                e.rpm(rec, 90.0 + rng.normal(0, 0.5))
        if f.gcs_statustext and i % int(5 * f.rate) == 0:
            gcs.heartbeat(rec, mav_type=6)
            gcs.statustext(rec, 6, "GCS hello")
    path.write_bytes(buf.getvalue())
    return path
