"""The fleets the live-monitor benchmarks stream (``monitor_load.py``, ``monitor_flood.py``): one 50 Hz
flight per airframe of ``configs/``, re-packed per aircraft with its own system id and start phase,
the monitor config that names them, and the sender process that streams them in real time."""

from __future__ import annotations

import random
from dataclasses import replace
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from groundfdi.monitor.demo import render
from groundfdi.profile import AircraftEntry, MonitorConfig, load_monitor_config

ROOT = Path(__file__).resolve().parent.parent

AIRFRAMES = ("banshee", "citation", "vireo")
SENDER = r"""
import os, socket, struct, sys, time
path, port, cpu = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
if cpu >= 0 and hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {cpu})
data = open(path, "rb").read()
recs, i = [], 0
while i < len(data):
    t, n = struct.unpack_from("<dH", data, i)
    recs.append((t, data[i + 10:i + 10 + n]))
    i += 10 + n
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
addr = ("127.0.0.1", port)
t0 = time.monotonic() + 0.2
lag = 0.0
k = 0
for t, b in recs:
    due = t0 + t
    d = due - time.monotonic()
    if d > 0.0005:
        time.sleep(d)
    else:
        lag = max(lag, -d)
    s.sendto(b, addr)
    k += 1
print(k, round(lag, 4), flush=True)
"""


def flights(fault_at: float, duration: float) -> dict[str, list[tuple[float, bytes]]]:
    """One 50 Hz flight per airframe (system id 1), record times from 0."""
    from groundfdi.sim import airdata, banshee, vireo

    bp = replace(banshee.scenario_params("banshee_nominal"), duration_s=duration,
                 rates=banshee.Rates(sim_rate_hz=50, vfr_hud=50.0, attitude=50.0, highres_imu=50.0, gps=5.0,
                                     global_position=5.0, rpm=10.0, scaled_pressure=5.0),
                 faults=(banshee.Fault("step", fault_at, 8.0),))
    ap = replace(airdata.nominal_params(1, duration_s=duration), dt=0.02,
                 faults=(airdata._fault("airspeed", "bias", fault_at, duration, 2.0),))
    vp = vireo.VireoFlight(duration_s=duration, telemetry_hz=46.0,
                           faults=(vireo.StuckElevon("right", -5.0, fault_at, "any"),))
    out = {
        "banshee": render(lambda em: banshee.fly(bp, em), 1),
        "citation": render(lambda em: airdata.fly(ap, em), 1),
        "vireo": render(lambda em: vireo.fly(vp, em), 1),
    }
    for k, recs in out.items():
        t0 = recs[0][0]
        out[k] = [(t - t0, b) for t, b in recs]
    return out


def fleet(base: dict[str, list[tuple[float, bytes]]], n: int, seed: int = 1) -> list[tuple[float, bytes]]:
    """N aircraft: the airframe flights re-packed with their own system id and start phase."""
    rng = random.Random(seed)
    out: list[tuple[float, bytes]] = []
    for k in range(1, n + 1):
        recs = base[AIRFRAMES[(k - 1) % 3]]
        rd = mavlink2.MAVLink(None)
        wr = mavlink2.MAVLink(None, srcSystem=k, srcComponent=1)
        phase = rng.uniform(0.0, 1.0)
        for t, b in recs:
            for m in rd.parse_buffer(b) or []:
                out.append((t + phase, bytes(m.pack(wr))))
    out.sort(key=lambda r: r[0])
    return out


_SNAPSHOT: list[Path] = []
_CFG: list[MonitorConfig] = []


def snapshot_configs(tmp: Path) -> Path:
    """Copy configs/ once, so a profile being edited meanwhile cannot change a run halfway."""
    import shutil

    if not _SNAPSHOT:
        dst = tmp / "configs"
        shutil.copytree(ROOT / "configs", dst)
        _CFG.append(load_monitor_config(dst / "monitor.toml"))  # fail now, not after minutes of trials
        _SNAPSHOT.append(dst)
    return _SNAPSHOT[0]


def fleet_config(n: int) -> MonitorConfig:
    d = _SNAPSHOT[0] if _SNAPSHOT else ROOT / "configs"
    cfg = _CFG[0] if _CFG else load_monitor_config(d / "monitor.toml")
    return replace(cfg, default_profile=str(d / "banshee.toml"), statustext_out=[],
                   aircraft={str(k): AircraftEntry(str(d / f"{AIRFRAMES[(k - 1) % 3]}.toml"), f"load {k}")
                             for k in range(1, n + 1)})
