"""Live monitor load: N simulated aircraft at 50 Hz, all their pipelines, in one process or sharded.

    python benchmarks/monitor_load.py [--n 5,10,20,30] [--workers 0,1,2] [--dashboard] [--profile]
                                      [--duration 40] [--update-docs]

The fleet cycles through the three airframes of ``configs/``: sys 1, 4, 7 ...
``banshee`` (health + airspeed), sys 2, 5, ... ``citation`` (health + airdata),
sys 3, 6, ... ``vireo`` (health + elevons). Each airframe's flight comes from
its simulator with the telemetry at 50 Hz (Banshee: ATTITUDE, HIGHRES_IMU,
VFR_HUD at 50 Hz; air-data: every 100 Hz message at 50 Hz; Vireo:
ATTITUDE/SERVO_OUTPUT_RAW at 46 Hz, a divisor of its 92 Hz controller), with
its fault after ``fault_at`` s; each aircraft gets its own system id and a
random start phase. A separate process streams the merged records in real time
over loopback UDP into the monitor, which runs in this process: on one asyncio
thread (``--workers 0``, the baseline) or as the ingest of ``--workers N`` worker
processes (``monitor --workers N``), each mode measured in the same run.
``--dashboard`` draws the real rich dashboard (``run_dashboard``, a full-screen
``Live``) into an off-screen 200x60 terminal during every trial. ``--pin`` pins
the in-process monitor to one core and the sender to the other.

Measured per mode and N, from the kernel's receive time stamp of every datagram:

- packet latency (received -> handled by its aircraft's pipelines, in its worker
  when sharded), p50/p99/max;
- STATUSTEXT latency (received -> alarm sent by the ingest: through the worker and back);
- backlog: datagrams lost in the socket (sent - received), frames dropped by a
  queue (in-process: an aircraft's; sharded: a worker that fell behind), and
  whether the latency grows (p50 of the last fifth of the run vs the first fifth);
- CPU: process time per message of the ingest (this process) and of the workers,
  beside ``replay`` of the same messages (the pipelines with no I/O);
- memory: RSS of the ingest and the workers at the end, and its growth over the
  last three quarters of the run; the load average per trial (the machine is shared).

N passes with no loss, none dropped, every message handled, no growing latency and
p99 latencies <= 50 ms; each mode stops at its first N that misses. ``--profile``
also runs the worker's code path on 10 s of the largest fleet in this process under
cProfile: the shares of the parse, the aircraft's own work and the pipeline steps,
and the pickling cost of the IPC.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import io
import os
import platform
import struct
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

from _fleet_streams import SENDER, fleet, fleet_config, flights, snapshot_configs  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402
from rich.console import Console  # noqa: E402

from groundfdi.monitor.daemon import Monitor  # noqa: E402
from groundfdi.monitor.dashboard import run_dashboard  # noqa: E402
from groundfdi.replay import replay  # noqa: E402


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def rss_of(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except OSError:
        return 0.0


def total_rss(mon: Monitor) -> float:
    """RSS of the ingest process and of every worker, MB."""
    return rss_mb() + (sum(rss_of(w.proc.pid) for w in mon.pool.workers) if mon.pool else 0.0)


def trial(n: int, recs: list[tuple[float, bytes]], tmp: Path, cpus: tuple[int, int], workers: int = 0,
          dashboard: bool = False) -> dict[str, Any]:
    path = tmp / f"fleet{n}.bin"
    path.write_bytes(b"".join(struct.pack("<dH", t, len(b)) + b for t, b in recs))
    cfg = fleet_config(n)
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [], tmp / f"alarms{n}.jsonl", measure=True, workers=workers,
                  dashboard=dashboard)
    alarm_log = mon.log
    out: dict[str, Any] = {"n": n, "workers": workers, "messages": len(recs)}
    rss: list[float] = []

    async def main() -> None:
        await mon.start()
        pool = mon.pool
        while pool is not None and not all(w.cpu_s > 0 for w in pool.workers):  # each has reported once
            await asyncio.sleep(0.05)
        stop = asyncio.Event()
        con = Console(file=io.StringIO(), force_terminal=True, width=200, height=60)
        dash = asyncio.create_task(run_dashboard(mon, stop, console=con)) if dashboard else None
        port = mon.links[0].local_address[1]
        proc = await asyncio.create_subprocess_exec(sys.executable, "-c", SENDER, str(path), str(port), str(cpus[1]),
                                                    stdout=asyncio.subprocess.PIPE)
        cpu0, wcpu0 = time.process_time(), pool.cpu_seconds() if pool else 0.0

        async def sample() -> None:
            while True:
                await asyncio.sleep(2.0)
                rss.append(total_rss(mon))

        sampler = asyncio.create_task(sample())
        line = await proc.stdout.readline()  # type: ignore[union-attr]
        await proc.wait()
        await asyncio.sleep(1.0)  # drain
        sampler.cancel()
        out["cpu_s"] = time.process_time() - cpu0
        out["rss_mb"] = total_rss(mon)
        sent, lag = line.split()
        out["sent"], out["sender_lag_s"] = int(sent), float(lag)
        stop.set()
        if dash is not None:
            await dash
        await mon.stop()
        out["worker_cpu_s"] = (pool.cpu_seconds() - wcpu0) if pool else 0.0

    asyncio.run(main())
    c = mon.links[0].counters
    order = np.argsort(np.frombuffer(mon.stats.packet_recv, dtype=float), kind="stable")
    lat = np.frombuffer(mon.stats.packet_latency, dtype=float)[order] * 1e3
    st = np.array(mon.stats.latencies) * 1e3
    k = max(1, lat.size // 5)
    fs = mon.stats.frames
    dropped = mon.stats.queue_dropped + (mon.pool.dropped if mon.pool else 0)
    out.update(
        received=c.datagrams, lost=out["sent"] - c.datagrams, handled=mon.stats.processed,
        max_backlog=mon.stats.max_backlog, queue_dropped=dropped,
        p50_ms=float(np.percentile(lat, 50)), p99_ms=float(np.percentile(lat, 99)), max_ms=float(lat.max()),
        p50_first_ms=float(np.percentile(lat[:k], 50)), p50_last_ms=float(np.percentile(lat[-k:], 50)),
        statustext=int(st.size), st_p99_ms=float(np.percentile(st, 99)) if st.size else float("nan"),
        st_max_ms=float(st.max()) if st.size else float("nan"),
        us_per_msg=out["cpu_s"] / max(1, c.messages) * 1e6,
        worker_us_per_msg=out["worker_cpu_s"] / max(1, c.messages) * 1e6, aircraft=len(mon.router.aircraft),
        fsync_max_ms=(alarm_log.fsync_max_s if alarm_log else 0.0) * 1e3,
        rss_growth_mb=(rss[-1] - rss[len(rss) // 4]) if len(rss) >= 4 else float("nan"),
        frames=fs.frames if fs else 0, render_ms=fs.render_ms if fs else float("nan"),
    )
    growing = out["p50_last_ms"] > 2.0 * out["p50_first_ms"] + 5.0
    out["passed"] = (out["lost"] == 0 and out["queue_dropped"] == 0 and out["handled"] == c.messages
                     and not growing and out["p99_ms"] <= 50.0 and (not st.size or out["st_p99_ms"] <= 50.0))
    gc.collect()
    return out


def replay_cost(recs: list[tuple[float, bytes]], n: int) -> float:
    """µs per message of ``replay`` of the same messages (pipelines, no I/O)."""
    mav = mavlink2.MAVLink(None)
    msgs = [(1_800_000_000.0 + t, m) for t, b in recs for m in (mav.parse_buffer(b) or [])]
    t0 = time.process_time()
    replay("fleet", config=fleet_config(n), messages=msgs)
    return (time.process_time() - t0) / len(msgs) * 1e6


def worker_shares(recs: list[tuple[float, bytes]], n: int, seconds: float) -> dict[str, float]:
    """The worker's code path (``worker.ShardWorker.frames``) on the first ``seconds`` of the fleet, in
    this process: µs per message without a profiler, then cProfile's shares of the parse
    (pymavlink's decode), the aircraft's own work (``Aircraft.handle`` less the pipeline steps) and the
    pipeline steps; and the IPC, one pickle round trip of the batches as the queue carries them."""
    import cProfile
    import pickle
    import pstats

    from groundfdi.monitor.worker import FRAMES, ShardWorker, WorkerSpec

    frames = [(b, 1_800_000_000.0 + t) for t, b in recs if t < seconds]
    batches = [frames[i:i + 64] for i in range(0, len(frames), 64)]

    def run(prof: Any = None) -> float:
        w = ShardWorker(WorkerSpec(0, 1, fleet_config(n), 1_800_000_000.0, 1.0, True, False, False), [].append)
        t0 = time.process_time()
        if prof:
            prof.enable()
        for b in batches:
            w.frames(b)
            w.flush()
        if prof:
            prof.disable()
        return time.process_time() - t0

    plain = run()
    prof = cProfile.Profile()
    run(prof)
    st = pstats.Stats(prof).stats  # type: ignore[attr-defined]

    def cum(file: str, name: str) -> float:
        return sum(v[3] for k, v in st.items() if k[0].endswith(file) and k[2] == name)

    route, step, parse = cum("router.py", "route"), cum("aircraft.py", "_step"), cum("ardupilotmega.py", "decode")
    t0 = time.process_time()
    for b in batches:
        pickle.loads(pickle.dumps((FRAMES, b), pickle.HIGHEST_PROTOCOL))
    ipc = time.process_time() - t0
    whole = parse + route
    return {"us_per_msg": plain / len(frames) * 1e6, "parse": parse / whole, "aircraft": (route - step) / whole,
            "pipelines": step / whole, "ipc_us_per_msg": ipc / len(frames) * 1e6}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", default="5,10,20,30", help="fleet sizes to try, ascending")
    ap.add_argument("--workers", default="0",
                    help="worker processes to try, e.g. 0,1,2 (0: the in-process monitor, the baseline of the run)")
    ap.add_argument("--dashboard", action="store_true",
                    help="the real rich dashboard, drawn into an off-screen 200x60 terminal, during every trial")
    ap.add_argument("--profile", action="store_true", help="also profile the worker's code path (parse, pipelines)")
    ap.add_argument("--duration", type=float, default=40.0, help="seconds of flight per trial")
    ap.add_argument("--fault-at", type=float, default=15.0)
    ap.add_argument("--pin", action="store_true",
                    help="pin the monitor to one core and the sender to the other (in-process only; on a machine "
                         "shared with other work this measures the other work more than the monitor)")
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
    per_ac = sum(rates.values()) / len(rates)
    print("per-aircraft message rates:", {k: round(v) for k, v in rates.items()}, flush=True)
    ns = [int(x) for x in a.n.split(",")]
    ws = [int(x) for x in a.workers.split(",")]
    fleets: dict[int, list[tuple[float, bytes]]] = {}
    results = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        for w in ws:
            for n in ns:
                recs = fleets.setdefault(n, fleet(base, n))
                r = trial(n, recs, tmp, cpus, w, a.dashboard)
                r["load"] = os.getloadavg()[0]
                results.append(r)
                print(f"workers={w} N={n}: " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                                         for k, v in r.items()), flush=True)
                if not r["passed"]:
                    break  # larger fleets of this mode only miss more
        replay_us = replay_cost(fleets[ns[0]], ns[0])
        big = max(fleets)
        shares = worker_shares(fleets[big], big, 10.0) if a.profile else None
    lines = [
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, 2 cores shared with "
        f"other work: load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end (1-minute, per "
        f"trial in the table). The sender in another process; {a.duration:.0f} s of flight per trial, faults at "
        f"{a.fault_at:.0f} s; the dashboard {'drawn (rich Live, 200x60, off screen)' if a.dashboard else 'off'}. "
        "Per-aircraft telemetry: " + ", ".join(f"{k} {v:.0f} msg/s" for k, v in rates.items())
        + f" (fleet: the three airframes in turn). Replay of the same messages (the pipelines with no I/O): "
        f"{replay_us:.0f} µs/msg.",
        "",
        "| workers | N | msg/s | lost | dropped | packet latency p50 / p99 / max [ms] | p50 first / last fifth [ms] "
        "| STATUSTEXT n, p99 [ms] | CPU µs/msg ingest / workers | cores used | RSS [MB], growth | frames, ms each "
        "| load | passed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        cores = (r["cpu_s"] + r["worker_cpu_s"]) / (a.duration + 1.2)
        lines.append(
            f"| {r['workers']} | {r['n']} | {r['messages'] / a.duration:.0f} | {r['lost']} | {r['queue_dropped']} | "
            f"{r['p50_ms']:.2f} / {r['p99_ms']:.1f} / {r['max_ms']:.0f} | {r['p50_first_ms']:.2f} / "
            f"{r['p50_last_ms']:.2f} | {r['statustext']}, {r['st_p99_ms']:.1f} | "
            f"{r['us_per_msg']:.0f} / {r['worker_us_per_msg']:.0f} | {cores:.2f} | {r['rss_mb']:.0f}, "
            f"{r['rss_growth_mb']:+.0f} | {r['frames']}, {r['render_ms']:.0f} | {r['load']:.1f} | "
            f"{'yes' if r['passed'] else 'no'} |")
    lines.append("")
    for w in ws:
        mine = [r for r in results if r["workers"] == w]
        ok = [r for r in mine if r["passed"]]
        best = ok[-1] if ok else None
        cost = float(np.median([r["us_per_msg"] + r["worker_us_per_msg"] for r in mine]))
        ingest = float(np.median([r["us_per_msg"] for r in mine]))
        cap = (f"one core saturates at about {1e6 / (cost * per_ac):.0f} aircraft" if w == 0 else
               f"the ingest alone would saturate its core at about {1e6 / (ingest * per_ac):.0f} aircraft, and "
               f"ingest + workers the 2 cores at about {2e6 / (cost * per_ac):.0f}")
        lines.append(f"- **workers = {w}**{' (in-process, the baseline)' if w == 0 else ''}: largest N passing "
                     f"**{best['n'] if best else 'none'}**" + (f" (p99 {best['p99_ms']:.1f} ms, STATUSTEXT p99 "
                     f"{best['st_p99_ms']:.1f} ms)" if best else "") + f"; {cap} (CPU µs per message x "
                     f"{per_ac:.0f} msg/s per aircraft).")
    lines += ["", "Passed: no datagram lost, none dropped in a queue, every message handled, no growing latency, "
              "packet and STATUSTEXT latency p99 <= 50 ms; each mode stops at its first miss. Latency is from the "
              "kernel's receive time stamp to the message handled by its aircraft (in the worker when sharded) "
              "and to the STATUSTEXT sent (through the workers and back)."]
    if shares:
        lines += ["", f"Profile of the worker's code path on 10 s of the {big}-aircraft fleet, in one process "
                  f"(`--profile`): {shares['us_per_msg']:.0f} µs/msg; of it the parse (pymavlink's decode) "
                  f"{shares['parse']:.0%}, the aircraft's own bookkeeping (clock, signals, duplicates) "
                  f"{shares['aircraft']:.0%}, the pipeline steps {shares['pipelines']:.0%}; the IPC, one pickle "
                  f"round trip of the batches, {shares['ipc_us_per_msg']:.1f} µs/msg."]
    text = "\n".join(lines)
    print(text)
    if a.update_docs:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from _docs import update_section

        cmd = "python benchmarks/monitor_load.py " + " ".join(sys.argv[1:])
        update_section("live monitor load, sharded over worker processes (issue 12 item 6)", text, cmd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
