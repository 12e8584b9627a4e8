"""Why did the airspeed pipeline raise this alarm? One lightplane flight, replayed and dissected.

    python benchmarks/lightplane_diagnose.py AIRFRAME SEED [--kind "step +2"] [--profile P]
        [--before 60] [--every 5] [--plot out.png] [--out out/lightplane]

Replays the cached log of benchmarks/lightplane_eval.py (simulated if missing) with the calibrated
profile of that evaluation (or ``--profile``) and prints, for each raised airspeed event, the
residual levels against their thresholds (z = |level| / h; R1, R2, R3, R5), the GLRTs against
gamma, the estimators' state and the simulator's truth (throttle, flaps, shaft speed, flight-path
angle, bank) from ``--before`` seconds before it to 5 s after, every ``--every`` seconds, and which
test crossed first (1.0: the decision, the freeze fraction: the halt). ``--plot`` draws the same.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from lightplane_eval import (  # noqa: E402
    AIRFRAMES,
    FLIGHT_S,
    PROFILES,
    fault_seed,
    log_path,
    make_log,
    work_dir,
)
from lightplane_score import CATALOGUE  # noqa: E402

from groundfdi.sim import lightplane as lp  # noqa: E402

#: the tests of one step, as (label, statistic series, threshold series)
TESTS = (("R1", "level_r1", "h_r1"), ("R2", "level_r2", "h_r2"), ("R3", "level_r3", "h_r3"),
         ("R5", "level_r5", "h_r5"), ("g1", "glrt_r1", "gamma_r1"), ("g2", "glrt_r2", "gamma_r2"),
         ("g3", "glrt_r3", "gamma_r3"))
TRUTH = ("tas", "throttle", "flap", "n", "gamma", "bank", "thrust", "drag")


def ratios(s: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """z of every test: |statistic| / threshold."""
    return {lab: np.abs(s[x]) / s[h] for lab, x, h in TESTS}


def first_crossings(t: np.ndarray, z: dict[str, np.ndarray], t0: float, t1: float, level: float) -> list[str]:
    """Each test's first time above ``level`` in [t0, t1], earliest first."""
    on = (t >= t0) & (t <= t1)
    out = []
    for lab, zz in z.items():
        idx = np.flatnonzero(on & (zz > level))
        if idx.size:
            out.append((t[idx[0]], lab))
    return [f"{lab}@{tt:.1f}s" for tt, lab in sorted(out)]


def dissect(events: list[dict[str, Any]], s: dict[str, np.ndarray], truth: dict[str, np.ndarray], before: float,
            every: float, freeze: float) -> list[str]:
    t = s["t"]
    z = ratios(s)
    tt = truth["t"]
    lines: list[str] = []
    for e in events:
        te = e["t"]
        lines += ["", f"=== {e['severity']} {e['fault']} raised at {te:.1f} s: {e.get('message', '')}",
                  f"    evidence {e.get('evidence', {})}",
                  f"    first above 1 in the last {before:g} s: "
                  + ", ".join(first_crossings(t, z, te - before, te + 0.5, 1.0)),
                  f"    first above {freeze:g} (halt): " + ", ".join(first_crossings(t, z, te - before, te + 0.5,
                                                                                     freeze))]
        head = (f"    {'t':>6} {'tas':>5} {'thr':>4} {'flap':>4} {'n':>5} {'gam':>5} {'bank':>5} | "
                + " ".join(f"{lab:>10}" for lab, _, _ in TESTS)
                + f" | {'a_hat':>6} {'th_uu':>7} {'adapt':>5} {'start':>5} {'gps':>5} {'chi2 p/pr/g':>17}")
        lines.append(head)
        for tk in np.arange(max(te - before, t[0]), te + 5.0 + 1e-9, every):
            i = min(int(np.searchsorted(t, tk)), t.size - 1)
            j = min(int(np.searchsorted(tt, tk)), tt.size - 1)
            tr = {k: truth[k][j] for k in TRUTH}
            cells = []
            for lab, x, _h in TESTS:
                mark = "*" if z[lab][i] > 1.0 else ("+" if z[lab][i] > freeze else " ")
                cells.append(f"{s[x][i]:+6.2f}/{z[lab][i]:3.1f}{mark}"[-10:].rjust(10))
            chi = "/".join(f"{s[k][i]:.0f}" if math.isfinite(s[k][i]) else "-"
                           for k in ("chi2_pitot", "chi2_propulsion", "chi2_gps"))
            lines.append(f"    {t[i]:6.1f} {tr['tas']:5.1f} {tr['throttle']:4.2f} {tr['flap']:4.1f} "
                         f"{tr['n'] * 60:5.0f} {math.degrees(tr['gamma']):+5.1f} {math.degrees(tr['bank']):+5.0f} | "
                         + " ".join(cells)
                         + f" | {s['a_hat'][i]:6.3f} {s['theta_uu'][i]:+7.4f} {s['adapting'][i]:5.0f} "
                         f"{s['level_start'][i]:5.0f} {s['gps_incons'][i]:5.2f} {chi:>17}")
    return lines


def plot(path: str, s: dict[str, np.ndarray], truth: dict[str, np.ndarray], events: list[dict[str, Any]],
         title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    z = ratios(s)
    fig, ax = plt.subplots(4, 1, figsize=(13, 10), sharex=True)
    for lab in ("R1", "R2", "R3", "R5"):
        ax[0].plot(s["t"], z[lab], label=lab, lw=0.8)
    ax[0].axhline(1.0, color="k", lw=0.8)
    ax[0].set_ylabel("|level| / h")
    ax[0].set_ylim(0, 2.5)
    for lab in ("g1", "g2", "g3"):
        ax[1].plot(s["t"], z[lab], label=lab, lw=0.8)
    ax[1].axhline(1.0, color="k", lw=0.8)
    ax[1].set_ylabel("GLRT / gamma")
    ax[1].set_ylim(0, 2.5)
    ax[2].plot(s["t"], s["a_hat"], label="a_hat")
    ax2 = ax[2].twinx()
    ax2.plot(s["t"], s["theta_uu"], color="C1", label="theta_uu")
    ax2.plot(s["t"], s["adapting"] * 0.01, color="C2", label="adapting (x0.01)")
    ax[2].set_ylabel("a_hat")
    ax2.set_ylabel("theta_uu")
    tt = truth["t"]
    ax[3].plot(tt, truth["throttle"], label="throttle")
    ax[3].plot(tt, truth["flap"] / 10.0, label="flap / 10 deg")
    ax[3].plot(tt, np.degrees(truth["gamma"]) / 10.0, label="gamma / 10 deg")
    ax[3].plot(tt, truth["n"] / np.nanmax(truth["n"]), label="n / n_max")
    ax[3].set_xlabel("t [s]")
    for a in (*ax, ):
        for e in events:
            a.axvline(e["t"], color="r", ls="--", lw=0.8)
        a.legend(loc="upper right", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("airframe", choices=list(AIRFRAMES))
    ap.add_argument("seed", type=int)
    ap.add_argument("--kind", default="", help="a benchmarks/lightplane_score.py catalogue name ('' fault-free)")
    ap.add_argument("--profile", help="default: the calibrated profile of lightplane_eval.py's work directory")
    ap.add_argument("--out", default=str(ROOT / "out" / "lightplane"))
    ap.add_argument("--before", type=float, default=60.0)
    ap.add_argument("--every", type=float, default=5.0)
    ap.add_argument("--plot")
    a = ap.parse_args()
    if a.kind and a.kind not in CATALOGUE:
        raise SystemExit(f"unknown fault kind {a.kind!r}; known: {', '.join(CATALOGUE)}")
    work = work_dir(a.out)
    profile = a.profile or str(work / f"{a.airframe}.calibrated.toml")
    if not Path(profile).is_file():
        raise SystemExit(f"no profile {profile}: run benchmarks/lightplane_eval.py first, or pass --profile "
                         f"(the uncalibrated one: {PROFILES / (a.airframe + '.toml')})")
    log = log_path(work / "logs", a.airframe, a.seed, a.kind)
    make_log((str(log), a.airframe, a.seed, a.kind))
    from groundfdi.pipelines.airspeed import AirspeedParams
    from groundfdi.profile import load_profile
    from groundfdi.replay import replay

    res = replay(log, airframe=profile, record_series=True)
    s = dict(next(iter(res.series.values()))["airspeed"])
    fl = lp.seeded_flight(a.airframe, a.seed, FLIGHT_S, (CATALOGUE[a.kind][0],) if a.kind else ())
    s["t"] = s["t"] - fl.boot_offset_s  # series on the boot clock, events and truth on the log's
    events = [e for e in res.events if e["state"] == "raised" and e["pipeline"] == "airspeed"
              and e["severity"] != "info"]
    truth = lp.run(fl).truth
    p: AirspeedParams = load_profile(profile).pipelines["airspeed"]
    print(f"{a.airframe} seed {a.seed} {a.kind or 'fault-free'}: {len(events)} raised airspeed events; "
          f"log {log}; profile {profile}")
    if a.kind:
        print(f"(fault flights of this kind are seeded as {fault_seed(a.kind, list(AIRFRAMES).index(a.airframe))} "
              "in the held-out set)")
    print("\n".join(dissect(events, s, truth, a.before, a.every, p.level_freeze_fraction)))
    if a.plot:
        plot(a.plot, s, truth, events, f"{a.airframe} seed {a.seed} {a.kind or 'fault-free'}")
        print(f"wrote {a.plot}")


if __name__ == "__main__":
    main()
