"""Client memory of ``groundfdi fleet calibrate`` on N and 4N logs, against what the per-sample
map used to bring to the client; the fleet profile against ``calibrate``'s on the same logs.

    nice python benchmarks/fleet_calibrate_memory.py [--logs 3] [--update-docs]

For each pipeline, two corpora of fault-free logs: airdata, prefixes of
``replay_logs/airdata_nominal.tlog`` (12 %, 16 %, 20 %, ... of it in turn, so every log differs);
airspeed, seeded ``banshee_nominal`` flights (seeds 1.., 4 min each). Each corpus is calibrated
on a ``dask scheduler`` and a ``dask worker --nworkers 2 --nthreads 1`` started as processes on
loopback (as on a real cluster: the scheduler's own bookkeeping is not the client's), with
``tracemalloc`` tracing this process, the client; after a serial run (``calibrate``, which loads
every module the fits import) whose written profile it is compared with. Figures per run: the
client's traced peak; the bytes of the summaries brought back (pickled), all rounds together and
the largest single one; the bytes of the kept per-log statistics, which the map before this
change brought to the client whole.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from groundfdi.calibrate import calibrator  # noqa: E402
from groundfdi.fleet.engine import ClusterCorpus, open_client  # noqa: E402
from groundfdi.sim import simulate  # noqa: E402


def _nbytes(x: Any) -> int:
    import numpy as np

    if isinstance(x, np.ndarray):
        return x.nbytes
    if isinstance(x, dict):
        return sum(_nbytes(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return sum(_nbytes(v) for v in x)
    return 8 if isinstance(x, (int, float)) else 0


class Metered(ClusterCorpus):
    """The fleet corpus, counting the bytes of what reaches the client and of what stays kept."""

    def __init__(self, client: Any) -> None:
        super().__init__(client)
        self.kept_bytes = 0
        self.summary_bytes = 0
        self.largest = 0
        self.rounds = 0

    def keep(self, fn: Callable[..., Any], args: Any) -> list[Any]:
        kept = super().keep(fn, args)
        self.kept_bytes += sum(super().each(_nbytes, kept))  # not a summary: uncounted
        return kept

    def each(self, fn: Callable[..., Any], kept: Any, *extra: Any, per_log: Any = None) -> Any:
        self.rounds += 1
        for out in super().each(fn, kept, *extra, per_log=per_log):
            size = len(pickle.dumps(out))
            self.summary_bytes += size
            self.largest = max(self.largest, size)
            yield out


def airdata_logs(d: Path, n: int) -> list[Path]:
    data = (ROOT / "replay_logs" / "airdata_nominal.tlog").read_bytes()
    out = []
    for i in range(n):
        p = d / f"airdata_{i:03d}.tlog"
        p.write_bytes(data[: len(data) * (12 + 4 * (i % 5)) // 100])
        out.append(p)
    return out


def airspeed_logs(d: Path, n: int) -> list[Path]:
    out = []
    for i in range(n):
        p, _ = simulate("banshee_nominal", d / f"banshee_{i:03d}.tlog", i + 1)
        out.append(Path(p))
    return out


PIPELINES = {"airdata": ("citation", airdata_logs), "airspeed": ("banshee", airspeed_logs)}


def measure(client: Any, pipeline: str, profile: Path, logs: list[Path], d: Path) -> dict[str, Any]:
    fn = calibrator(pipeline)
    serial = d / f"{pipeline}_{len(logs)}_serial.toml"
    fn(logs, profile, serial, 0.01)  # first: every module the fits import is loaded before the tracing
    corpus = Metered(client)
    out = d / f"{pipeline}_{len(logs)}_fleet.toml"
    tracemalloc.start()
    t0 = time.perf_counter()
    fn(logs, profile, out, 0.01, mapper=corpus)
    wall = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {"pipeline": pipeline, "logs": len(logs), "peak": peak, "kept": corpus.kept_bytes,
            "summaries": corpus.summary_bytes, "largest": corpus.largest, "rounds": corpus.rounds, "wall": wall,
            "same": out.read_text() == serial.read_text()}


def start_cluster(d: Path) -> tuple[str, list[subprocess.Popen]]:
    """A scheduler and two single-thread workers as processes on loopback: (address, processes)."""
    sched = d / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file", str(sched)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    while not sched.is_file():
        time.sleep(0.1)
    addr = json.loads(sched.read_text())["address"]
    procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nworkers", "2",
                                   "--nthreads", "1", "--no-dashboard", "--local-directory", str(d)], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    return addr, procs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--logs", type=int, default=3, help="N: the corpora have N and 4 N logs")
    ap.add_argument("--pipeline", choices=sorted(PIPELINES), action="append")
    ap.add_argument("--update-docs", action="store_true")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        addr, procs = start_cluster(d)
        try:
            client = open_client(scheduler=addr)
            client.wait_for_workers(2, timeout=60)
            for pipeline in a.pipeline or sorted(PIPELINES):
                name, make = PIPELINES[pipeline]
                logs = make(d, 4 * a.logs)
                for n in (a.logs, 4 * a.logs):
                    r = measure(client, pipeline, ROOT / "configs" / f"{name}.toml", logs[:n], d)
                    rows.append(r)
                    print(f"{pipeline} {n} logs: client peak {r['peak'] / 1e6:.2f} MB, summaries "
                          f"{r['summaries'] / 1e3:.0f} kB in {r['rounds']} rounds "
                          f"(largest {r['largest'] / 1e3:.1f} kB), "
                          f"kept on the workers {r['kept'] / 1e6:.1f} MB, {r['wall']:.0f} s, profile = calibrate's: "
                          f"{r['same']}", flush=True)
            client.close()
        finally:
            for p in reversed(procs):
                p.terminate()
                p.wait()
    body = ["| pipeline | logs | client peak MB (traced) | summaries to the client kB (rounds; largest kB) | "
            "per-log statistics kept on the workers MB (the old map's transfer) | profile = `calibrate`'s |",
            "|---|---|---|---|---|---|"]
    for r in rows:
        same = "yes" if r["same"] else "NO"
        body.append(f"| {r['pipeline']} | {r['logs']} | {r['peak'] / 1e6:.2f} | {r['summaries'] / 1e3:.0f} "
                    f"({r['rounds']}; {r['largest'] / 1e3:.1f}) | {r['kept'] / 1e6:.1f} | {same} |")
    print("\n".join(body))
    if a.update_docs:
        from _docs import update_section

        update_section("Fleet calibrate: client memory", "\n".join(body),
                       f"nice python benchmarks/fleet_calibrate_memory.py --logs {a.logs}")


if __name__ == "__main__":
    main()
