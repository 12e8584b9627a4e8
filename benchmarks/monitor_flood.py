"""Live monitor under a flood: three aircraft streaming while one process floods the monitor's port.

    python benchmarks/monitor_flood.py [--duration 40] [--fault-at 15] [--update-docs]

The three airframes of ``benchmarks/monitor_load.py`` (sys 1 ``banshee``, sys 2 ``citation``,
sys 3 ``vireo``, telemetry at 50 Hz, each with its fault after ``fault_at`` s), streamed in real
time over loopback UDP by a sender process into a monitor in this process, twice in the same run:

- **baseline**: no flood;
- **flood**: a second process sends, as fast as this machine lets one process send, a pool of
  junk for the whole flight: random bytes, malformed MAVLink made from the flights' own frames
  (bad CRC, wrong length, truncated, unknown incompat flags, unknown message ids, MAVLink 1
  garbage) and valid-CRC frames of system ids the config does not name (``tests/floodgen.py``).

Measured per run: the flood's send rate, what the monitor's socket received and what the kernel
dropped (sent - received), the fraction of the aircraft's packets handled by their pipelines
(goal >= 95 %), the link's drop counters, the fault alarms (sysid, pipeline, fault, sensor) with
the vehicle time of their first raise, compared with the baseline's, and the RSS of the monitor's
process once a second (flat: last fifth vs the first fifth after start-up).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import platform
import socket
import struct
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tests")]

from _fleet_streams import SENDER, fleet, fleet_config, flights, snapshot_configs  # noqa: E402
from floodgen import FLOODER, foreign_frames, junk_pool  # noqa: E402
from monitor_load import rss_mb  # noqa: E402

from groundfdi.events import Event  # noqa: E402
from groundfdi.monitor.daemon import Monitor  # noqa: E402

AIRCRAFT = (1, 2, 3)
DRAIN_S = 1.0


def trial(recs: list[tuple[float, bytes]], pool: list[bytes] | None, tmp: Path, tag: str,
          others: set[int] | None = None) -> dict[str, Any]:
    """One run: the fleet streamed in real time, with the flood ``pool`` sent meanwhile (None: none)."""
    fleet_path = tmp / "fleet.bin"
    if not fleet_path.exists():
        fleet_path.write_bytes(b"".join(struct.pack("<dH", t, len(b)) + b for t, b in recs))
    events: list[Event] = []
    mon = Monitor(fleet_config(len(AIRCRAFT)), ["udpin:127.0.0.1:0"], [], tmp / f"alarms-{tag}.jsonl",
                  sinks=[events.append])
    out: dict[str, Any] = {"run": tag, "aircraft_sent": len(recs), "flood_sent": 0, "flood_rate": 0.0}
    rss: list[float] = []

    def pin() -> None:  # the senders on the other core (--pin)
        if others:
            os.sched_setaffinity(0, others)

    async def sample_rss() -> None:
        while True:
            rss.append(rss_mb())
            await asyncio.sleep(1.0)

    async def main() -> None:
        await mon.start()
        port = mon.links[0].local_address[1]
        out["rcvbuf"] = getattr(mon.links[0], "rcvbuf", 0)
        sampler = asyncio.create_task(sample_rss())
        flood = None
        stop_file, result = tmp / f"stop-{tag}", tmp / f"flood-{tag}.txt"
        if pool is not None:
            pool_file = tmp / "pool.bin"
            pool_file.write_bytes(b"".join(struct.pack("<H", len(j)) + j for j in pool))
            flood = await asyncio.create_subprocess_exec(sys.executable, "-c", FLOODER, str(pool_file), str(port),
                                                         "0", "0", str(result), str(stop_file), preexec_fn=pin)
        cpu0, wall0 = time.process_time(), time.monotonic()
        proc = await asyncio.create_subprocess_exec(sys.executable, "-c", SENDER, str(fleet_path), str(port), "-1",
                                                    stdout=asyncio.subprocess.PIPE, preexec_fn=pin)
        line = await proc.stdout.readline()  # type: ignore[union-attr]
        await proc.wait()
        if flood is not None:
            stop_file.write_text("")
            await flood.wait()
            k, secs = result.read_text().split()
            out["flood_sent"], out["flood_rate"] = int(k), int(k) / float(secs)
        await asyncio.sleep(DRAIN_S)
        out["cpu_s"] = time.process_time() - cpu0
        out["cpu"] = out["cpu_s"] / (time.monotonic() - wall0)
        sampler.cancel()
        out["aircraft_sent"] = int(line.split()[0])
        await mon.stop()

    asyncio.run(main())
    c = mon.links[0].counters
    handled = sum(ac.link.messages for s, ac in mon.router.aircraft.items() if s in AIRCRAFT)
    counters = {k: v for k, v in vars(c).items() if isinstance(v, int) and v and k not in ("bytes", "sent")}
    first: dict[tuple[int, str, str, str], float] = {}
    for e in events:
        if e.state == "raised" and e.severity in ("critical", "warning") and e.pipeline != "link":
            first.setdefault((e.sysid, e.pipeline, e.fault, e.sensor), e.time_boot_s)
    k = max(1, len(rss) // 5)
    body = rss[2:] or rss  # after start-up
    out.update(received=c.datagrams, kernel_dropped=out["aircraft_sent"] + out["flood_sent"] - c.datagrams,
               handled=handled, processed=handled / out["aircraft_sent"], counters=counters, alarms=first,
               queue_dropped=mon.stats.queue_dropped, rss_first=sum(body[:k]) / k, rss_last=sum(body[-k:]) / k,
               rss_max=max(body), strangers=sorted(mon.router.not_diagnosed),
               not_aircraft=sorted(s for s in mon.router.aircraft if s not in AIRCRAFT))
    return out


def drain_cost(pool: list[bytes], rounds: int = 10, per_round: int = 5000) -> float:
    """µs of the monitor's CPU per flood datagram: the socket filled while its reader is paused,
    then drained; only the draining is timed (process time, so other work on the machine does not
    count)."""
    mon = Monitor(fleet_config(len(AIRCRAFT)), ["udpin:127.0.0.1:0"], [], None)
    cost = [0.0, 0]

    async def main() -> None:
        await mon.start()
        link = mon.links[0]
        tr = link._transport
        tr.loop.remove_reader(tr.sock.fileno())
        drain = tr._drain_batch if getattr(tr, "batch", None) is not None else tr._drain
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        addr = ("127.0.0.1", link.local_address[1])
        for r in range(rounds):
            for i in range(per_round):
                s.sendto(pool[(r * per_round + i) % len(pool)], addr)
            n0, t0 = link.counters.datagrams, time.process_time()
            while True:
                before = link.counters.datagrams
                drain()
                if link.counters.datagrams == before:
                    break
            cost[0] += time.process_time() - t0
            cost[1] += link.counters.datagrams - n0
        s.close()
        await mon.stop()

    asyncio.run(main())
    return cost[0] / max(1, cost[1]) * 1e6


def compare(base: dict[tuple, float], got: dict[tuple, float]) -> str:
    missed = [k for k in base if k not in got]
    extra = [k for k in got if k not in base]
    dts = [got[k] - base[k] for k in base if k in got]
    parts = [f"{len(base) - len(missed)} of {len(base)} baseline alarms"]
    if dts:
        parts.append(f"first raise {min(dts):+.2f} to {max(dts):+.2f} s vehicle time from the baseline's")
    if missed:
        parts.append("missed: " + ", ".join(f"sys{k[0]} {k[1]}/{k[2]}/{k[3]}" for k in missed))
    if extra:
        parts.append("spurious: " + ", ".join(f"sys{k[0]} {k[1]}/{k[2]}/{k[3]}" for k in extra))
    return "; ".join(parts)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=40.0, help="seconds of flight per run")
    ap.add_argument("--fault-at", type=float, default=15.0)
    ap.add_argument("--label", default="", help="what code this run measures (written into the docs)")
    ap.add_argument("--pin", action="store_true",
                    help="the monitor on one core, the flood and the aircraft's sender on the other")
    ap.add_argument("--update-docs", action="store_true")
    a = ap.parse_args()
    others: set[int] | None = None
    if a.pin and hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) >= 2:
        cpus = sorted(os.sched_getaffinity(0))
        others = set(cpus[1:])
        os.sched_setaffinity(0, {cpus[0]})
    keep = tempfile.TemporaryDirectory()
    snapshot_configs(Path(keep.name))
    base = flights(a.fault_at, a.duration)
    recs = fleet(base, len(AIRCRAFT))
    real = [b for _t, b in recs]
    pool = junk_pool(real) + foreign_frames(real)
    t0 = time.time()
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        runs = [trial(recs, None, tmp, "baseline", others), trial(recs, pool, tmp, "flood", others)]
    for r in runs:
        print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
    ref = runs[0]["alarms"]
    lines = [
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, load average "
        f"{os.getloadavg()[0]:.1f} at the end (other work on the 2 cores); {a.duration:.0f} s of flight per run "
        f"(sys 1 banshee, 2 citation, 3 vireo at 50 Hz, faults at {a.fault_at:.0f} s), {len(recs)} aircraft "
        f"packets; the flood pool: {len(pool)} datagrams (random bytes, malformed MAVLink, valid frames of "
        f"sysids 42/77/201), sent in a loop by one process; {time.time() - t0:.0f} s in all"
        + ("; the monitor pinned to one core, the flood and the aircraft's sender to the other." if others else ".")
        + (f" Code: {a.label}." if a.label else ""),
        "",
        "| run | flood sent [datagrams/s] | received | kernel dropped | monitor CPU | aircraft packets handled | "
        "link counters | RSS first / last fifth / max [MB] | alarms against the baseline |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        ctr = ", ".join(f"{k} {v}" for k, v in r["counters"].items())
        lines.append(
            f"| {r['run']} | {r['flood_rate']:.0f} | {r['received']} | {r['kernel_dropped']} | {r['cpu']:.0%} | "
            f"{r['handled']} of {r['aircraft_sent']} ({r['processed']:.1%}) | {ctr} | {r['rss_first']:.0f} / "
            f"{r['rss_last']:.0f} / {r['rss_max']:.0f} | "
            + ("(the baseline: " + ", ".join(f"sys{k[0]} {k[1]}/{k[2]} at {v:.1f} s" for k, v in ref.items()) + ")"
               if r is runs[0] else compare(ref, r["alarms"])) + " |")
    us = drain_cost(pool)
    lines += ["", f"The flood's cost to the monitor: {us:.2f} µs of CPU per flood datagram (50 000 of the pool "
              f"queued in the socket, then drained; process time), so one core takes {1e6 / us / 1e3:.0f} k "
              f"datagrams/s; the monitor got {runs[1]['cpu']:.0%} of a core during the flood run.",
              f"Receive buffer granted by the kernel: {runs[0]['rcvbuf']} bytes." if runs[0]["rcvbuf"] else ""]
    text = "\n".join(lines)
    print(text)
    if a.update_docs:
        from _docs import update_section

        cmd = "python benchmarks/monitor_flood.py " + " ".join(x for x in sys.argv[1:] if x != "--update-docs")
        update_section("live monitor under a flood (issue 12)", text, cmd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
