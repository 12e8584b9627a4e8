"""The pitot-only tests (response, triangle) on the Banshee: calibrated as ``groundfdi calibrate`` would
fit them, do they add false alarms, and do they keep the isolation cases? (docs/airspeed.md, "The
pitot-only tests").

    python benchmarks/airspeed_pitot_only_banshee.py [--cal-flights 8] [--hours 2]

Calibrates the Banshee profile on --cal-flights fault-free flights (seeds 100+, as
benchmarks/airspeed_eval.py), then replays --hours of other fault-free flights (seeds 1000+) and the
pitot / GPS / propulsion isolation cases of airspeed_eval (seeds 3300+, 3400+, 3500+, 4 each) twice:
with the calibrated thresholds and with both tests off (thresholds 0), and prints both.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from airspeed_common import banshee, calibrated, flight  # noqa: E402
from airspeed_eval import false_alarms, scenario_rate  # noqa: E402

from groundfdi.sim import banshee as sim  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cal-flights", type=int, default=8)
    ap.add_argument("--hours", type=float, default=2.0)
    a = ap.parse_args()
    t0, c0 = time.perf_counter(), time.process_time()
    prof = banshee()
    P, report = calibrated(prof, list(range(100, 100 + a.cal_flights)), params=prof.pipelines["airspeed"])
    print("\n".join(x for x in report.splitlines() if "response" in x or "triangle" in x), flush=True)
    cases = (("pitot step +8 m/s",
              lambda s: (flight(s, duration_s=420, faults=(sim.Fault("step", 300.0, 8.0),)), 300.0),
              "airspeed_sensor", 3300),
             ("GPS ground-speed bias +6 m/s",
              lambda s: (flight(s, duration_s=420, faults=(sim.Fault("gps_step", 300.0, 6.0),)), 300.0), "gps", 3400),
             ("30 % thrust loss",
              lambda s: (flight(s, duration_s=420, faults=(sim.Fault("thrust_loss", 300.0, 0.3),)), 300.0),
              "propulsion", 3500))
    for name, params in (("calibrated", P), ("off", replace(P, response_threshold=0.0,
                                                             triangle_threshold=0.0))):
        lines, summary = false_alarms(params, prof, a.hours)
        print(f"--- pitot-only tests {name}: {summary['alarms']} false alarms in {summary['hours']:.1f} h", flush=True)
        print("\n".join(x for x in lines if x.startswith("- ")), flush=True)
        for label, make, fault, seed0 in cases:
            ok, d, notes = scenario_rate(params, prof, make, 4, fault, seed0)
            print(f"{label}: {ok}/4 first diagnosis {fault}, delays {[round(x, 1) for x in d]} {notes}", flush=True)
    print(f"wall {time.perf_counter() - t0:.0f} s, CPU {time.process_time() - c0:.0f} s")


if __name__ == "__main__":
    main()
