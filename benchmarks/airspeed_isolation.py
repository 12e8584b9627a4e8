"""A larger isolation study of the ``airspeed`` pipeline (issue 3: pitot, GPS-velocity and propulsion
faults each isolated correctly in >= 95 % of trials), on held-out seeds 5300+ (the evaluation's
10-trial sets use 3300+), with the committed configs/banshee.toml.

    python benchmarks/airspeed_isolation.py [--trials 30]

Prints one line per trial and a summary per fault and turbulence class (quoted in docs/airspeed.md).
"""

from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from airspeed_common import banshee, flight, run_flight  # noqa: E402

from groundfdi.sim import banshee as sim  # noqa: E402

FAULTS = {"pitot": (5300, "airspeed_sensor", sim.Fault("step", 300.0, 8.0)),
          "gps": (5400, "gps", sim.Fault("gps_step", 300.0, 6.0)),
          "propulsion": (5500, "propulsion", sim.Fault("thrust_loss", 300.0, 0.3))}


def trial(job: tuple[str, int]) -> tuple[str, int, str, bool, object]:
    name, seed = job
    prof = banshee()
    _, want, fault = FAULTS[name]
    fp = flight(seed, duration_s=420, faults=(fault,))
    o = run_flight(prof.pipelines["airspeed"], prof, fp)
    first = min(o.first.items(), key=lambda kv: kv[1]) if o.first else None
    ok = first is not None and first[0] == want and first[1] >= 300.0
    return name, seed, fp.turbulence, ok, first


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    jobs = [(n, s0 + k) for n, (s0, _, _) in FAULTS.items() for k in range(a.trials)]
    summary: dict[str, dict[str, list[int]]] = {}
    with Pool(a.workers) as pool:
        for name, seed, turb, ok, first in pool.imap(trial, jobs):
            print(f"{name} seed {seed} ({turb}): first diagnosis {first} -> {'ok' if ok else 'WRONG/MISSED'}",
                  flush=True)
            row = summary.setdefault(name, {}).setdefault(turb, [0, 0])
            row[0] += ok
            row[1] += 1
    for name, by in summary.items():
        total = sum(v[0] for v in by.values()), sum(v[1] for v in by.values())
        print(f"{name}: {total[0]}/{total[1]} correct; " + ", ".join(f"{t} {v[0]}/{v[1]}" for t, v in by.items()))


if __name__ == "__main__":
    main()
