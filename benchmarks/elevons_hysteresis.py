"""Raise hysteresis of the elevons alarm: wrong-elevon-first and detection delay vs hysteresis.

    python benchmarks/elevons_hysteresis.py [--held-out]

Flies the Table-4-like points of ``elevons_eval.py`` (its seeds, or with
``--held-out`` 4 other seeds per point), runs the elevons pipeline and reports,
for each hysteresis H, how often the wrong elevon's model stays selected for H
before the right one does, and the first time the right one does (the
operator alarm's delay). Results: docs/elevons.md, "The operator alarm waits".
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import elevons_eval as E  # noqa: E402

from groundfdi.profile import load_profile  # noqa: E402


def sustained(mask: np.ndarray, t: np.ndarray, after: float, hold: float) -> float | None:
    """Seconds after ``after`` at which ``mask`` has been true for ``hold`` seconds."""
    start = None
    for k in np.where(t >= after)[0]:
        if mask[k]:
            start = t[k] if start is None else start
            if t[k] - start >= hold:
                return float(t[k] - after)
        else:
            start = None
    return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--held-out", action="store_true")
    a = ap.parse_args()
    prof = load_profile("vireo")
    params = prof.pipelines["elevons"]
    rows = []
    for name in E.POINTS:
        base = list(E.VIREO_SCENARIOS).index(name) + 1
        seeds = [5000 + 37 * j + base for j in range(4)] if a.held_out else \
            [base if j == 0 else 100 * (j + 1) + base for j in range(3)]
        spec = E.VIREO_SCENARIOS[name]
        for seed in seeds:
            run = E.simulate_vireo(E.VireoFlight(duration_s=spec.duration, seed=seed, faults=spec.faults,
                                                 turbulence=spec.turbulence))
            if not run.faults:
                continue
            f = run.faults[0]
            s = E.fly(params, prof, run)
            good, bad = ("prob_left", "prob_right") if f.fault.startswith("left") else ("prob_right", "prob_left")
            rows.append((s["t"], s[good] > 0.5, s[bad] > 0.5, f.t_start))
    for hold in (0.0, 0.5, 1.0, 1.5, 2.0):
        wrong, dets = 0, []
        for t, g, b, tf in rows:
            tg, tb = sustained(g, t, tf, hold), sustained(b, t, tf, hold)
            wrong += tb is not None and (tg is None or tb < tg)
            if tg is not None:
                dets.append(tg)
        print(f"H={hold:.1f} s: wrong first {wrong}/{len(rows)}, missed {len(rows) - len(dets)}, "
              f"detection median {np.median(dets):.2f} s, max {max(dets):.2f} s")


if __name__ == "__main__":
    main()
