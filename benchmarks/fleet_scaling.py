"""Fleet scaling: ``groundfdi fleet check`` on 1 and 2 Dask workers against the serial loop.

    nice python benchmarks/fleet_scaling.py [--flights 200] [--update-docs]

Writes ``--flights`` seeded simulated flights (the seven vireo scenarios in turn, seed = the
flight's index: 70-110 s each, with their truth files) into a temporary directory, then times
three ways of checking them, in the same run and interleaved (the corpus in rounds of
``--round`` logs; in each round the three take turns, in a rotating order, so a change of the
shared machine's load falls on all three alike):

- serial: ``check_task`` on every log one after another in this process (the serial ``check``
  loop, plus the row building);
- ``run_checks`` on a LocalCluster of 1 and on one of 2 process workers (both started before,
  their start timed apart);
- the scheduler's round trip per task: ``map_logs`` of a task that does nothing, 2 workers.

Figures: speed-up T_serial / T_n, parallel efficiency T_serial / (n T_n), overhead per task
(T_1 - T_serial) / flights; the rows of the three are checked identical (wall time aside). The
load average at each round is printed: the machine's 2 cores are shared.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from groundfdi.fleet.engine import close_client, map_logs, open_client  # noqa: E402
from groundfdi.fleet.run import find_fleet_logs, run_checks  # noqa: E402
from groundfdi.fleet.store import sort_rows  # noqa: E402
from groundfdi.fleet.tasks import TIMING_COLUMNS, check_task  # noqa: E402
from groundfdi.sim import load_scenarios, simulate  # noqa: E402


def corpus(d: Path, n: int) -> list[Path]:
    names = sorted(k for k in load_scenarios() if k.startswith("vireo_") and not k.endswith("_calm"))
    for i in range(n):
        simulate(names[i % len(names)], d / f"f{i:04d}_{names[i % len(names)]}.tlog", seed=i)
    return find_fleet_logs([d])


def _noop(i: int) -> int:
    return i


def stable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flights", type=int, default=200)
    ap.add_argument("--round", type=int, default=25, help="logs per round of the three runs")
    ap.add_argument("--update-docs", action="store_true")
    a = ap.parse_args()
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        logs = corpus(Path(tmp), a.flights)
        gen_s = time.perf_counter() - t
        clients, starts = {}, {}
        for n in (1, 2):
            t = time.perf_counter()
            clients[n] = open_client(workers=n)
            clients[n].wait_for_workers(n)
            starts[n] = time.perf_counter() - t
        times = {"serial": 0.0, 1: 0.0, 2: 0.0}
        rows: dict = {k: [] for k in times}
        modes = list(times)
        try:
            for i in range(0, len(logs), a.round):
                part = logs[i:i + a.round]
                loads.append(os.getloadavg()[0])
                k = (i // a.round) % 3
                for mode in modes[k:] + modes[:k]:
                    t = time.perf_counter()
                    if mode == "serial":
                        rows[mode] += [r for log in part for r in check_task(str(log))]
                    else:
                        rows[mode] += run_checks(clients[mode], part, None)
                    times[mode] += time.perf_counter() - t
                print(f"{i + len(part)} logs: " + ", ".join(f"{m} {v:.1f} s" for m, v in times.items())
                      + f" (load {loads[-1]:.2f})", flush=True)
            t = time.perf_counter()
            for _ in map_logs(clients[2], _noop, [(i, (i,)) for i in range(len(logs))]):
                pass
            noop_s = (time.perf_counter() - t) / len(logs)
        finally:
            for c in clients.values():
                close_client(c)
    loads.append(os.getloadavg()[0])
    serial = sort_rows(rows["serial"])
    same = all(stable(sort_rows(rows[n])) == stable(serial) for n in (1, 2))
    t_serial = times["serial"]
    hours = sum({r["log"]: r["duration_s"] for r in serial}.values()) / 3600
    over = (times[1] - t_serial) / len(logs)
    passed = len({r["log"] for r in serial if r["log_passed"]})
    body = (
        f"{len(logs)} simulated vireo flights ({hours:.2f} h of flight, written in {gen_s:.0f} s; {passed} pass their "
        f"truth check), {platform.machine()}, {os.cpu_count()} cores shared with other work: load average "
        f"{min(loads):.1f} to {max(loads):.1f} during the run (niced), so the three runs are interleaved in rounds "
        f"of {a.round} logs.\n\n"
        "| run | wall s | speed-up | parallel efficiency | flight h per wall h |\n|---|---|---|---|---|\n"
        f"| serial loop (baseline, same run) | {t_serial:.1f} | 1.00 | - | {hours * 3600 / t_serial:.0f} |\n"
        + "".join(f"| fleet check, {n} worker{'s' if n > 1 else ''} | {times[n]:.1f} | {t_serial / times[n]:.2f} | "
                  f"{t_serial / (n * times[n]):.2f} | {hours * 3600 / times[n]:.0f} |\n" for n in (1, 2))
        + (f"\nOverhead per task (1 worker against the serial loop): {1000 * over:.1f} ms "
           f"({100 * over * len(logs) / t_serial:.1f} % of a task)" if over > 0 else
           f"\nOverhead per task (1 worker against the serial loop): none measurable (the worker was "
           f"{-1000 * over:.0f} ms per task faster than the serial loop, within the noise of this load)")
        + "; a task doing nothing takes "
        f"{1000 * noop_s:.1f} ms per task through the scheduler (2 workers). Cluster start (not in the times): "
        f"{starts[1]:.1f} s for 1 worker, {starts[2]:.1f} s for 2. Rows identical in the three runs (wall time "
        f"aside): {'yes' if same else 'NO'}."
    )
    print(body)
    if a.update_docs:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from _docs import update_section

        update_section("fleet check scaling (issue 15)", body,
                       "nice python benchmarks/fleet_scaling.py --update-docs")


if __name__ == "__main__":
    main()
