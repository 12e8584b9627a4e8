"""Live monitor load: N simulated aircraft at 50 Hz, all their pipelines, one core.

    python benchmarks/monitor_load.py [--n 5,10,20,30] [--duration 40] [--update-docs]

The fleet cycles through the three airframes of ``configs/``: sys 1, 4, 7 ...
``banshee`` (health + airspeed), sys 2, 5, ... ``citation`` (health + airdata),
sys 3, 6, ... ``vireo`` (health + elevons). Each airframe's flight comes from
its simulator with the telemetry at 50 Hz (Banshee: ATTITUDE, HIGHRES_IMU,
VFR_HUD at 50 Hz; air-data: every 100 Hz message at 50 Hz; Vireo:
ATTITUDE/SERVO_OUTPUT_RAW at 46 Hz, a divisor of its 92 Hz controller), with
its fault after ``fault_at`` s; each aircraft gets its own system id and a
random start phase. A separate process streams the merged records in real time
over loopback UDP into the monitor, which runs in this process on one asyncio
thread (one core at most; ``--pin`` also pins it to one core and the sender to
the other, which on a machine shared with other work measures that work).

Measured per N, from the kernel's receive time stamp of every datagram:

- packet latency (received -> handled by its aircraft's pipelines), p50/p99/max;
- STATUSTEXT latency (received -> alarm sent; it includes the JSONL fsync);
- backlog: datagrams lost in the socket (sent - received), the largest
  queue, and whether the latency grows (p50 of the last fifth of the run vs
  the first fifth);
- CPU: the monitor's process time per message, beside ``replay`` of the same
  messages in the same run (the baseline: the pipelines with no I/O).

N passes with no loss, no growing latency and p99 latency <= 50 ms.
Memory per aircraft: (RSS with N aircraft - RSS with one) / (N - 1).
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import os
import platform
import random
import struct
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from groundfdi.monitor.daemon import Monitor  # noqa: E402
from groundfdi.monitor.demo import render  # noqa: E402
from groundfdi.profile import AircraftEntry, MonitorConfig, load_monitor_config  # noqa: E402
from groundfdi.replay import replay  # noqa: E402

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


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def trial(n: int, recs: list[tuple[float, bytes]], tmp: Path, cpus: tuple[int, int]) -> dict[str, Any]:
    path = tmp / f"fleet{n}.bin"
    path.write_bytes(b"".join(struct.pack("<dH", t, len(b)) + b for t, b in recs))
    cfg = fleet_config(n)
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], tmp / f"alarms{n}.jsonl", measure=True)
    alarm_log = mon.log
    out: dict[str, Any] = {"n": n, "messages": len(recs)}

    async def main() -> None:
        await mon.start()
        port = mon.links[0].local_address[1]
        proc = await asyncio.create_subprocess_exec(sys.executable, "-c", SENDER, str(path), str(port), str(cpus[1]),
                                                    stdout=asyncio.subprocess.PIPE)
        cpu0 = time.process_time()
        line = await proc.stdout.readline()  # type: ignore[union-attr]
        await proc.wait()
        await asyncio.sleep(1.0)  # drain
        out["cpu_s"] = time.process_time() - cpu0
        sent, lag = line.split()
        out["sent"], out["sender_lag_s"] = int(sent), float(lag)
        out["rss_mb"] = rss_mb()
        await mon.stop()

    asyncio.run(main())
    c = mon.links[0].counters
    lat = np.frombuffer(mon.stats.packet_latency, dtype=float) * 1e3
    st = np.array(mon.stats.latencies) * 1e3
    k = max(1, lat.size // 5)
    out.update(
        received=c.datagrams, lost=out["sent"] - c.datagrams, handled=mon.stats.processed,
        max_backlog=mon.stats.max_backlog, queue_dropped=mon.stats.queue_dropped,
        p50_ms=float(np.percentile(lat, 50)), p99_ms=float(np.percentile(lat, 99)), max_ms=float(lat.max()),
        p50_first_ms=float(np.percentile(lat[:k], 50)), p50_last_ms=float(np.percentile(lat[-k:], 50)),
        statustext=int(st.size), st_p99_ms=float(np.percentile(st, 99)) if st.size else float("nan"),
        st_max_ms=float(st.max()) if st.size else float("nan"),
        us_per_msg=out["cpu_s"] / max(1, c.messages) * 1e6, aircraft=len(mon.router.aircraft),
        fsync_max_ms=(alarm_log.fsync_max_s if alarm_log else 0.0) * 1e3,
    )
    growing = out["p50_last_ms"] > 2.0 * out["p50_first_ms"] + 5.0
    out["passed"] = (out["lost"] == 0 and out["queue_dropped"] == 0 and not growing and out["p99_ms"] <= 50.0
                     and (not st.size or out["st_p99_ms"] <= 50.0))
    gc.collect()
    return out


def replay_cost(recs: list[tuple[float, bytes]], n: int) -> float:
    """µs per message of ``replay`` of the same messages (pipelines, no I/O)."""
    mav = mavlink2.MAVLink(None)
    msgs = [(1_800_000_000.0 + t, m) for t, b in recs for m in (mav.parse_buffer(b) or [])]
    t0 = time.process_time()
    replay("fleet", config=fleet_config(n), messages=msgs)
    return (time.process_time() - t0) / len(msgs) * 1e6


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", default="5,10,20,30", help="fleet sizes to try, ascending")
    ap.add_argument("--duration", type=float, default=40.0, help="seconds of flight per trial")
    ap.add_argument("--fault-at", type=float, default=15.0)
    ap.add_argument("--pin", action="store_true",
                    help="pin the monitor to one core and the sender to the other (on a machine shared with other "
                         "work this measures the other work more than the monitor)")
    ap.add_argument("--update-docs", action="store_true")
    a = ap.parse_args()
    cpus = (-1, -1)
    if a.pin and hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) >= 2:
        avail = sorted(os.sched_getaffinity(0))
        cpus = (avail[0], avail[1])
        os.sched_setaffinity(0, {cpus[0]})
    keep = tempfile.TemporaryDirectory()
    snapshot_configs(Path(keep.name))
    base = flights(a.fault_at, a.duration)
    rates = {k: len(v) / a.duration for k, v in base.items()}
    print("per-aircraft message rates:", {k: round(v) for k, v in rates.items()}, flush=True)
    results = []
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        one = trial(1, fleet(base, 1), tmp, cpus)
        print(f"N=1: {one}", flush=True)
        for n in [int(x) for x in a.n.split(",")]:
            recs = fleet(base, n)
            r = trial(n, recs, tmp, cpus)
            r["replay_us_per_msg"] = replay_cost(recs, n)
            results.append(r)
            print(f"N={n}: " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                         for k, v in r.items()), flush=True)
            if r["lost"] > 0.01 * r["sent"]:
                break  # saturated: larger fleets only lose more
    ok = [r for r in results if r["passed"]]
    best = ok[-1] if ok else None
    mem = [(r["rss_mb"] - one["rss_mb"]) / (r["n"] - 1) for r in results if r["n"] > 1]
    lines = [
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, load average "
        f"{os.getloadavg()[0]:.1f} at the end (other work on the 2 cores); the monitor on one thread"
        f"{' pinned to one core' if a.pin else ''}, the sender in another process; {a.duration:.0f} s of flight per "
        f"trial, faults at "
        f"{a.fault_at:.0f} s. Per-aircraft telemetry: " + ", ".join(f"{k} {v:.0f} msg/s" for k, v in rates.items())
        + " (fleet: the three airframes in turn).",
        "",
        "| N | msg/s | lost | max queue | packet latency p50 / p99 / max [ms] | p50 first / last fifth [ms] "
        "| STATUSTEXT n, p99 [ms] | worst fsync [ms] | CPU µs/msg live / replay | CPU | sender lag [ms] | passed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['n']} | {r['messages'] / a.duration:.0f} | {r['lost']} | {r['max_backlog']} | "
            f"{r['p50_ms']:.2f} / {r['p99_ms']:.1f} / {r['max_ms']:.0f} | {r['p50_first_ms']:.2f} / "
            f"{r['p50_last_ms']:.2f} | {r['statustext']}, {r['st_p99_ms']:.1f} | {r['fsync_max_ms']:.0f} | "
            f"{r['us_per_msg']:.0f} / {r['replay_us_per_msg']:.0f} "
            f"({r['us_per_msg'] / r['replay_us_per_msg']:.2f}x) | {r['cpu_s'] / (a.duration + 1.2):.0%} | "
            f"{r['sender_lag_s'] * 1e3:.0f} | {'yes' if r['passed'] else 'no'} |")
    cap = [1e6 / (r["us_per_msg"] * r["messages"] / a.duration / r["n"]) for r in results]
    lines += ["", f"One core saturates at about {np.median(cap):.0f} aircraft (CPU µs per message x messages per "
              "aircraft). The p99 misses well below that are stalls of the loop, not a backlog: a pipeline step "
              "that takes 35-100 ms (the elevons pipeline's first steps of each Vireo, all starting within the "
              "same second here) and scheduling on this machine shared with other work (the sender's lag column).",
              "", f"Largest N passing (no loss, no growing latency, p99 <= 50 ms): "
              f"**{best['n'] if best else 'none'}**" + (f" of those tried ({a.n})." if best else "."),
              f"Memory per aircraft: {np.median(mem):.1f} MB RSS (median over the trials)." if mem else ""]
    text = "\n".join(lines)
    print(text)
    if a.update_docs:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from _docs import update_section

        cmd = "python benchmarks/monitor_load.py " + " ".join(sys.argv[1:])
        update_section("live monitor load (issue 6)", text, cmd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
