"""Evaluation of the ``elevons`` pipeline on simulated Vireo flights (groundfdi.sim.vireo).

1. Table-4-like test points (right elevon stuck at -5, -6, -7 deg; left stuck too), in
   straight-and-level legs and in banked turns, each at several seeds: MMAE (method C)
   detection / isolation times and stuck-position errors, method A detection times, on
   the same flights.
2. One simulated hour without faults (rectangular pattern with turns, light Dryden
   turbulence): alarms of both methods.
3. The evaluator gain g of (14): since RES does not depend on g, the recorded RES series
   are re-evaluated offline for several g.

Writes its tables into docs/elevons.md between the ``<!-- eval:... -->`` markers.

    /tmp/venv/bin/python benchmarks/elevons_eval.py [--seeds 3] [--hour 3600] [--no-write]
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path
from typing import Any

import numpy as np

from groundfdi.methods.mmae import PosteriorEvaluator
from groundfdi.pipelines.elevons import ElevonsPipeline
from groundfdi.profile import load_profile
from groundfdi.signals import SignalState
from groundfdi.sim.vireo import VIREO_SCENARIOS, VireoFlight, simulate_vireo

DOC = Path(__file__).resolve().parent.parent / "docs" / "elevons.md"
SIGNALS = ("elevon_left", "elevon_right", "roll", "p", "r")
POINTS = [n for n, s in VIREO_SCENARIOS.items() if s.faults and s.turbulence == "light"]
GAINS = (0.04, 1e-2, 1e-3, 3e-4, 1e-4, 3e-5)


def fly(params: Any, profile: Any, run: Any) -> dict[str, np.ndarray]:
    """Run the pipeline over a flight; returns the series (and the active flags) per step."""
    pl = ElevonsPipeline(params, profile)
    c = run.contract()
    t = run.t
    sig = SignalState()
    keys = ("prob_nominal", "prob_left", "prob_right", "res_nominal", "res_left", "res_right",
            "stuck_left_deg", "stuck_right_deg", "parity_residual")
    out = {k: np.full(len(t), np.nan) for k in keys}
    out["parity_active"] = np.zeros(len(t), bool)
    out["evaluated"] = np.zeros(len(t), bool)
    for k in range(len(t)):
        tk = float(t[k])
        for n in SIGNALS:
            sig.value[n] = float(c[n][k])
            sig.time[n] = tk
        verdicts = pl.step(tk, sig)
        if verdicts:
            out["evaluated"][k] = True
            for name in keys:
                out[name][k] = pl.series[name]
            out["parity_active"][k] = any(v.active for v in verdicts if v.fault == "elevon_parity")
    out["t"] = t
    return out


def first_time(mask: np.ndarray, t: np.ndarray, after: float) -> float | None:
    idx = np.nonzero(mask & (t >= after))[0]
    return None if idx.size == 0 else float(t[idx[0]] - after)


def episodes(mask: np.ndarray) -> int:
    m = np.asarray(mask, bool)
    return int(np.count_nonzero(m[1:] & ~m[:-1]) + (1 if m.size and m[0] else 0))


def offline_probabilities(res: np.ndarray, evaluated: np.ndarray, gain: float, params: Any) -> np.ndarray:
    ev = PosteriorEvaluator(params.priors, gain, params.gate, params.gate_min_filters, params.floor)
    p = np.zeros_like(res)
    for k in range(len(res)):
        if evaluated[k]:
            ev.update(res[k])
        p[k] = ev.p
    return p


def test_point(name: str, seed: int, params: Any, profile: Any) -> dict[str, Any]:
    spec = VIREO_SCENARIOS[name]
    run = simulate_vireo(VireoFlight(duration_s=spec.duration, seed=seed, faults=spec.faults,
                                     turbulence=spec.turbulence))
    if not run.faults:
        return {}
    f = run.faults[0]
    s = fly(params, profile, run)
    t = s["t"]
    tf = f.t_start
    good, bad = ("prob_left", "prob_right") if f.fault.startswith("left") else ("prob_right", "prob_left")
    side = "left" if f.fault.startswith("left") else "right"
    t_good = first_time(s[good] > params.select_probability, t, tf)
    t_bad = first_time(s[bad] > params.select_probability, t, tf)
    pre = t < tf
    k_det = None if t_good is None else int(np.searchsorted(t, tf + t_good))
    k10 = int(np.searchsorted(t, tf + 10.0))
    est = s[f"stuck_{side}_deg"]
    res = np.column_stack([s["res_nominal"], s["res_left"], s["res_right"]])
    return {
        "name": name, "seed": seed, "phase": f.params.get("phase", ""), "truth": f.magnitude,
        "false_before": bool(np.any(s["prob_left"][pre] > 0.5) or np.any(s["prob_right"][pre] > 0.5)),
        "t_det": None if t_good is None and t_bad is None else min(x for x in (t_good, t_bad) if x is not None),
        "t_iso": t_good, "wrong_first": t_bad is not None and (t_good is None or t_bad < t_good),
        "wrong_ever": t_bad is not None,
        "err_det": None if k_det is None else float(est[k_det] - f.magnitude),
        "err_10": float(est[min(k10, len(t) - 1)] - f.magnitude),
        "t_a": first_time(s["parity_active"], t, tf),
        "a_false_before": bool(np.any(s["parity_active"][pre])),
        "res": res, "evaluated": s["evaluated"], "t": t, "tf": tf, "good": good,
    }


def fmt(x: float | None, nd: int = 2) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3, help="seeds per test point")
    ap.add_argument("--hour", type=float, default=3600.0, help="fault-free flight length [s]")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    profile = load_profile("vireo")
    params = profile.pipelines["elevons"]
    t0 = time.perf_counter()
    rows = []
    for name in POINTS:
        base = list(VIREO_SCENARIOS).index(name) + 1
        for j in range(args.seeds):
            seed = base if j == 0 else 100 * (j + 1) + base
            r = test_point(name, seed, params, profile)
            if r:
                rows.append(r)
                print(f"{name} seed {seed}: MMAE {fmt(r['t_det'])} s (iso {fmt(r['t_iso'])}, wrong first "
                      f"{r['wrong_first']}), err {fmt(r['err_det'])}/{fmt(r['err_10'])} deg, A {fmt(r['t_a'])} s",
                      flush=True)
    t_points = time.perf_counter() - t0

    t1 = time.perf_counter()
    hour = simulate_vireo(VireoFlight(duration_s=args.hour, seed=7, turbulence="light"))
    hs = fly(params, profile, hour)
    t_hour = time.perf_counter() - t1
    ev = hs["evaluated"]
    h_res = np.column_stack([hs["res_nominal"], hs["res_left"], hs["res_right"]])
    hour_row = {
        "mmae_left": episodes(hs["prob_left"] > 0.5), "mmae_right": episodes(hs["prob_right"] > 0.5),
        "pn_min": float(np.nanmin(hs["prob_nominal"][ev])),
        "a_alarms": episodes(hs["parity_active"]), "a_peak": float(np.nanmax(np.abs(hs["parity_residual"]))),
    }
    print("hour:", hour_row, f"({t_hour:.0f} s)", flush=True)

    # gain sweep, offline on the recorded RES
    sweep = []
    for g in GAINS:
        p_h = offline_probabilities(np.nan_to_num(h_res), ev, g, params)
        fa = episodes((p_h[:, 1] > 0.5) | (p_h[:, 2] > 0.5))
        dets, wrong_first, missed = [], 0, 0
        for r in rows:
            p = offline_probabilities(np.nan_to_num(r["res"]), r["evaluated"], g, params)
            gi = 1 if r["good"] == "prob_left" else 2
            tg = first_time(p[:, gi] > 0.5, r["t"], r["tf"])
            tb = first_time(p[:, 3 - gi] > 0.5, r["t"], r["tf"])
            if tg is None and tb is None:
                missed += 1
                continue
            dets.append(min(x for x in (tg, tb) if x is not None))
            wrong_first += int(tb is not None and (tg is None or tb < tg))
        sweep.append((g, fa, float(np.median(dets)) if dets else None, max(dets) if dets else None,
                      wrong_first, missed))
        print(f"gain {g:g}: hour alarms {fa}, median det {sweep[-1][2]}, wrong first {wrong_first}, "
              f"missed {missed}", flush=True)

    lines = ["| test point | seed | phase | stuck [°] | MMAE detect [s] | right model [s] | "
             "other elevon first | error at detection [°] | error 10 s later [°] | method A [s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r['name']}` | {r['seed']} | {r['phase']} | {r['truth']:+.0f} | {fmt(r['t_det'])} | "
                     f"{fmt(r['t_iso'])} | {'yes' if r['wrong_first'] else 'no'} | {fmt(r['err_det'], 1)} | "
                     f"{fmt(r['err_10'], 1)} | {fmt(r['t_a'])}{' (crossed before)' * r['a_false_before']} |")
    det = [r["t_det"] for r in rows if r["t_det"] is not None]
    ta = [r["t_a"] for r in rows if r["t_a"] is not None]
    lines.append("")
    lines.append(f"{len(rows)} flights: MMAE detected {len(det)}/{len(rows)} (median {np.median(det):.2f} s, "
                 f"max {max(det):.2f} s), selected the other elevon first in "
                 f"{sum(r['wrong_first'] for r in rows)}, ever in {sum(r['wrong_ever'] for r in rows)}; "
                 f"stuck model before the fault in {sum(r['false_before'] for r in rows)}. Method A detected "
                 f"{len(ta)}/{len(rows)} (median {np.median(ta):.2f} s), threshold crossed before the fault in "
                 f"{sum(r['a_false_before'] for r in rows)}. Wall time {t_points:.0f} s.")
    points_md = "\n".join(lines)
    hour_md = "\n".join([
        "| flight | MMAE left-stuck selections | MMAE right-stuck selections | min p_No | "
        "method A alarms | peak abs(e_p) [°/s] |",
        "|---|---|---|---|---|---|",
        f"| {args.hour / 3600:.2g} h, light turbulence, seed 7 | {hour_row['mmae_left']} | {hour_row['mmae_right']} | "
        f"{hour_row['pn_min']:.3f} | {hour_row['a_alarms']} | {hour_row['a_peak']:.1f} |",
        "", f"Wall time {t_hour:.0f} s (simulation and pipeline, shared 2-core machine)."])
    sweep_md = "\n".join(
        ["| gain g [1/deg²] | fault-free hour: selections | test points: median / max detection [s] | "
         "other elevon first | missed |", "|---|---|---|---|---|"]
        + [f"| {g:g} | {fa} | {fmt(md)} / {fmt(mx)} | {wf} | {ms} |" for g, fa, md, mx, wf, ms in sweep])
    print(points_md, hour_md, sweep_md, sep="\n\n")
    if not args.no_write:
        text = DOC.read_text()
        for tag, md in (("points", points_md), ("hour", hour_md), ("gain", sweep_md)):
            text = re.sub(rf"<!-- eval:{tag} -->.*?<!-- /eval:{tag} -->",
                          lambda _m, tag=tag, md=md: f"<!-- eval:{tag} -->\n{md}\n<!-- /eval:{tag} -->",
                          text, flags=re.S)
        DOC.write_text(text)
        print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
