"""Honest evaluation of the ``airspeed`` pipeline on flights unlike its own (issue 11, item 3).

    python benchmarks/lightplane_eval.py [--out out/lightplane] [--fault-free-hours 10]
        [--cal-flights 8] [--airframes trainer440,...] [--kinds "step +2,..."] [--procs 2]
        [--seed-base 1000]

``--seed-base 5000`` flies the *tuning* set (fault-free seeds 5000+, fault seeds 5100+) with the same
calibration: tune there, judge once on the held-out default (1000+ / 1100+). Only the held-out run
writes docs/lightplane-eval.md; every run writes its scores to WORK/scores_BASE.json.

1. simulate (seeded, cached under --out keyed by the simulator's source) per airframe
   --cal-flights fault-free calibration flights of 15 min (seeds 100 + 10 i + k) and the
   held-out flights: --fault-free-hours of fault-free flights over the airframes (seeds
   --seed-base+, 1000+ by default) and every fault kind of benchmarks/lightplane_score.py on every
   airframe (seeds --seed-base + 100 +);
   groundfdi.sim.lightplane, written as .tlog with truth files;
2. `groundfdi calibrate --pipeline airspeed` per airframe on its calibration logs, starting from
   the user-style profile benchmarks/lightplane/profiles/NAME.toml;
3. replay every held-out log with the calibrated profile (groundfdi.replay) and score it
   (benchmarks/lightplane_score.py: detection, delay, false alarms per hour, wrong isolations,
   undetermined warnings; a wrong isolation costs more than a miss);
4. print the tables and write them to docs/lightplane-eval.md.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from multiprocessing import Pool
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _docs import write_between_markers  # noqa: E402
from lightplane_score import CATALOGUE, FlightScore, cell, fmt_delays, score  # noqa: E402

from groundfdi.sim import lightplane as lp  # noqa: E402
from groundfdi.sim.lightplane_airframes import AIRFRAMES  # noqa: E402

PROFILES = ROOT / "benchmarks" / "lightplane" / "profiles"
DOC = ROOT / "docs" / "lightplane-eval.md"
FLIGHT_S = 900.0
CAL_SEED0, FREE_SEED0, FAULT_SEED0 = 100, 1000, 1100
#: the tuning set's --seed-base (fault-free 5000+, faults 5100+): never the held-out seeds
TUNING_SEED_BASE = 5000


def work_dir(out: str | Path) -> Path:
    """The cache of this simulator's logs and calibrated profiles."""
    return Path(out) / sim_key()


def fault_seed(kind: str, airframe_index: int, seed_base: int = FREE_SEED0) -> int:
    """The seed of a fault flight (kind, airframe) in the set starting at ``seed_base``."""
    return seed_base + (FAULT_SEED0 - FREE_SEED0) + 4 * list(CATALOGUE).index(kind) + airframe_index


def log_path(logs_dir: Path, airframe: str, seed: int, kind: str) -> Path:
    """Where the held-out (or tuning) flight of ``airframe``, ``seed``, ``kind`` ("" fault-free) is cached."""
    if not kind:
        return logs_dir / f"free_{airframe}_{seed}.tlog"
    slug = kind.split(" (")[0].replace(" ", "_").replace("/", "").replace("%", "pc")
    return logs_dir / f"fault_{airframe}_{slug}_{seed}.tlog"


def sim_key() -> str:
    """Hash of the simulator's source: a changed model never reuses cached logs."""
    h = hashlib.sha256()
    for name in ("lightplane.py", "lightplane_airframes.py", "lightplane_telemetry.py", "banshee.py"):
        h.update((ROOT / "groundfdi" / "sim" / name).read_bytes())
    return h.hexdigest()[:10]


def make_log(job: tuple[str, str, int, str]) -> tuple[str, float | None]:
    """Simulate one flight into ``path`` unless it is cached; returns (path, crash time)."""
    path, airframe, seed, kind = job
    p = Path(path)
    tp = lp.truth_path(p)
    if p.is_file() and tp.is_file():
        return path, json.loads(tp.read_text()).get("crash_t")
    faults = (CATALOGUE[kind][0],) if kind else ()
    _, _, rec = lp.write_flight(lp.seeded_flight(airframe, seed, FLIGHT_S, faults), p)
    return path, rec.crash_t


def calibrate(job: tuple[str, list[str], str, bool, str]) -> tuple[str, str]:
    """`groundfdi calibrate --pipeline airspeed` (the CLI, as a user runs it); returns (profile, report).
    With ``reuse`` an existing calibrated profile and its report (NAME.report.txt) are taken as they are."""
    airframe, logs, out, reuse, profiles = job
    rep = Path(out).with_suffix(".report.txt")
    if reuse and Path(out).is_file() and rep.is_file():
        return out, rep.read_text()
    cmd = [sys.executable, "-m", "groundfdi.cli", "calibrate", *logs, "--pipeline", "airspeed",
           "--profile", str(Path(profiles) / f"{airframe}.toml"), "--out", out]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "COLUMNS": "200"})
    if r.returncode != 0:
        raise SystemExit(f"calibrate {airframe} failed: {r.stderr.strip() or r.stdout.strip()}")
    rep.write_text(r.stdout)
    return out, r.stdout


def replay_score(job: tuple[str, str, str, int, str, float | None]) -> FlightScore:
    from groundfdi.replay import replay

    log, profile, airframe, seed, kind, crash_t = job
    res = replay(log, airframe=profile)
    hours = res.report["duration_s"] / 3600.0
    return score(res.events, airframe, kind, seed, hours, crash_t)


def tables(scores: list[FlightScore], airframes: list[str], kinds: list[str]) -> list[str]:
    out: list[str] = []
    free = [s for s in scores if not s.kind]
    faulty = [s for s in scores if s.kind]
    out += ["### Fault-free held-out flights", "",
            "| airframe | propeller | telemetry | flights | hours | false alarms | per hour |",
            "|---|---|---|---|---|---|---|"]
    for a in airframes:
        ss = [s for s in free if s.airframe == a]
        h = sum(s.hours for s in ss)
        n = sum(len(s.false_alarms) for s in ss)
        af = AIRFRAMES[a]
        prop = "constant speed" if af.propeller.constant_speed else "fixed pitch"
        out.append(f"| {a} ({af.mass:.0f} kg) | {prop} | {af.telemetry_hz} Hz | {len(ss)} | {h:.2f} | {n} | "
                   f"{n / h if h else 0:.2f} |")
    h = sum(s.hours for s in free)
    n = sum(len(s.false_alarms) for s in free)
    out.append(f"| **all** | | | {len(free)} | **{h:.2f}** | **{n}** | **{n / h if h else 0:.2f}** |")
    fa = [f"- {s.airframe} seed {s.seed}: {', '.join(s.false_alarms)}" for s in free if s.false_alarms]
    pre_h = sum(min(CATALOGUE[s.kind][0].t_start / 3600.0, s.hours) for s in faulty)
    pre_n = sum(len(s.false_alarms) for s in faulty)
    if pre_h > 0:
        fa.append(f"- with the {pre_h:.1f} h before the onset of the fault flights ({pre_n} alarms): "
                  f"{(n + pre_n) / (h + pre_h):.2f} false alarms per hour over {h + pre_h:.1f} h")
    out += ["", *fa, ""]

    out += ["### Fault flights per kind (all airframes)", "",
            f"Onset at {CATALOGUE[kinds[0]][0].t_start:.0f} s (the take-off bias at 0 s); delay = first correct "
            "isolation minus onset; cost per flight: 0 detected, 0.5 only an undetermined warning, 1 missed, "
            "3 any wrong isolation.", "",
            "| fault | detected | delay median (max) | wrong isolations (flights / alarms) | undetermined warnings | "
            "alarms before onset | cost |", "|---|---|---|---|---|---|---|"]
    for k in kinds:
        ss = [s for s in faulty if s.kind == k]
        if not ss:
            continue
        det = [s.detected_s for s in ss if s.detected_s is not None]
        wrong_f = sum(1 for s in ss if s.wrong)
        wrong_n = sum(len(s.wrong) for s in ss)
        warned = sum(1 for s in ss if s.warned_s is not None)
        pre = sum(len(s.false_alarms) for s in ss)
        out.append(f"| {k} | {len(det)}/{len(ss)} | {fmt_delays(det)} | {wrong_f} / {wrong_n} | {warned} | {pre} | "
                   f"{sum(s.cost for s in ss):g} |")
    det_all = sum(1 for s in faulty if s.detected_s is not None)
    out.append(f"| **all** | **{det_all}/{len(faulty)}** | | **{sum(1 for s in faulty if s.wrong)} / "
               f"{sum(len(s.wrong) for s in faulty)}** | {sum(1 for s in faulty if s.warned_s is not None)} | "
               f"{sum(len(s.false_alarms) for s in faulty)} | **{sum(s.cost for s in faulty):g}** |")

    out += ["", "### Per airframe", "",
            "| fault | " + " | ".join(airframes) + " |", "|---|" + "---|" * len(airframes)]
    for k in kinds:
        row = []
        for a in airframes:
            s = next((s for s in faulty if s.kind == k and s.airframe == a), None)
            row.append(cell(s) if s else "")
        out.append(f"| {k} | " + " | ".join(row) + " |")
    out.append("| **cost** | " + " | ".join(f"{sum(s.cost for s in faulty if s.airframe == a):g}"
                                            for a in airframes) + " |")
    pre = [f"- {s.airframe} {s.kind} (seed {s.seed}): {', '.join(s.false_alarms)}" for s in faulty if s.false_alarms]
    if pre:
        out += ["", "Alarms before the onset on fault flights (false alarms):", "", *pre]
    wrong = [f"- {s.airframe} {s.kind} (seed {s.seed}): {', '.join(s.wrong)}" for s in faulty if s.wrong]
    if wrong:
        out += ["", "Wrong isolations (pipeline/fault, time after onset):", "", *wrong]
    other = [f"- {s.airframe} {s.kind or 'fault-free'} (seed {s.seed}): {', '.join(s.other)}" for s in scores
             if s.other]
    if other:
        out += ["", "Other raised events, not scored (no diagnosis):", "", *other]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "lightplane"), help="cache and work directory")
    ap.add_argument("--fault-free-hours", type=float, default=10.0)
    ap.add_argument("--cal-flights", type=int, default=8, help="calibration flights of 15 min per airframe")
    ap.add_argument("--airframes", default=",".join(AIRFRAMES))
    ap.add_argument("--kinds", default=",".join(CATALOGUE), help="comma-separated catalogue names")
    ap.add_argument("--procs", type=int, default=2, choices=(1, 2))
    ap.add_argument("--no-doc", action="store_true", help="print only, do not write docs/lightplane-eval.md")
    ap.add_argument("--replay-airframes", default="", help="replay only these airframes' held-out flights "
                    "(the seeds stay those of the whole --airframes set)")
    ap.add_argument("--logs-only", action="store_true", help="simulate the logs into the cache and stop")
    ap.add_argument("--reuse-calibration", action="store_true",
                    help="take the calibrated profiles already in the work directory (while iterating)")
    ap.add_argument("--profiles", default=str(PROFILES), help="the user-style profiles NAME.toml to calibrate "
                    "(another directory: a variant judged beside the committed ones; give it its own --out)")
    ap.add_argument("--seed-base", type=int, default=FREE_SEED0,
                    help=f"first fault-free seed (fault flights from +100): {FREE_SEED0} held out, "
                    f"{TUNING_SEED_BASE} the tuning set (never writes the doc)")
    a = ap.parse_args()
    t0 = time.perf_counter()
    airframes = [x for x in a.airframes.split(",") if x]
    kinds = [x for x in a.kinds.split(",") if x]
    bad = [x for x in airframes if x not in AIRFRAMES] + [x for x in kinds if x not in CATALOGUE]
    if bad:
        raise SystemExit(f"unknown airframe or fault kind: {', '.join(bad)}")
    work = work_dir(a.out)
    logs_dir = work / "logs"
    jobs: list[tuple[str, str, int, str]] = []
    cal: dict[str, list[str]] = {}
    for i, af in enumerate(airframes):
        for k in range(a.cal_flights):
            seed = CAL_SEED0 + 10 * i + k
            path = str(logs_dir / f"cal_{af}_{seed}.tlog")
            cal.setdefault(af, []).append(path)
            jobs.append((path, af, seed, ""))
    held: list[tuple[str, str, int, str]] = []
    n_free = round(a.fault_free_hours * 3600 / FLIGHT_S)
    for j in range(n_free):
        af, seed = airframes[j % len(airframes)], a.seed_base + j
        held.append((str(log_path(logs_dir, af, seed, "")), af, seed, ""))
    for kind in CATALOGUE:
        if kind not in kinds:
            continue
        for i, af in enumerate(airframes):
            seed = fault_seed(kind, i, a.seed_base)
            held.append((str(log_path(logs_dir, af, seed, kind)), af, seed, kind))
    if a.replay_airframes:  # the same seeds and assignment, only these airframes' flights
        keep = set(a.replay_airframes.split(","))
        held = [h for h in held if h[1] in keep]
        n_free = sum(1 for h in held if not h[3])
    with Pool(a.procs) as pool:
        made = dict(pool.map(make_log, jobs + held, chunksize=1))
        print(f"{len(jobs)} calibration and {len(held)} held-out logs in {logs_dir} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        if a.logs_only:
            return
        cal_jobs = [(af, cal[af], str(work / f"{af}.calibrated.toml"), a.reuse_calibration, a.profiles)
                    for af in airframes]
        reports = dict(zip(airframes, pool.map(calibrate, cal_jobs, chunksize=1), strict=True))
        print(f"calibrated ({time.perf_counter() - t0:.0f} s)", flush=True)
        rjobs = [(p, reports[af][0], af, seed, kind, made[p]) for p, af, seed, kind in held]
        scores = []
        partial = work / f"scores_{a.seed_base}.partial.json"
        for sc in pool.imap(replay_score, rjobs, chunksize=1):  # in order; the partial file grows as they come
            scores.append(sc)
            partial.write_text(json.dumps([vars(x) for x in scores], indent=1))
    crashed = [f"{p} at {t:.0f} s" for p, t in made.items() if t is not None]
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                         cwd=ROOT).stdout.strip()
    body = tables(scores, airframes, kinds)
    what = "held-out" if a.seed_base == FREE_SEED0 else "tuning"
    (work / f"scores_{a.seed_base}.json").write_text(json.dumps([vars(s) for s in scores], indent=1))
    cmd = "python benchmarks/lightplane_eval.py " + " ".join(sys.argv[1:])
    head = [f"Command: `{cmd.strip()}`; pipeline at commit `{rev}`; simulator `{work.name}`; "
            f"{len(jobs)} calibration flights ({a.cal_flights} x 15 min per airframe, seeds "
            f"{CAL_SEED0}+), {n_free} fault-free {what} flights (seeds {a.seed_base}+), "
            f"{len(held) - n_free} fault flights (seeds {a.seed_base + FAULT_SEED0 - FREE_SEED0}+); wall time "
            f"{time.perf_counter() - t0:.0f} s with {a.procs} processes.", ""]
    if crashed:
        head += ["Logs that end early (the aircraft hit the ground): " + "; ".join(crashed), ""]
    text = "\n".join(head + body)
    print(text)
    for af in airframes:
        print(f"\n--- calibration {af}\n{reports[af][1]}")
    if not a.no_doc and a.seed_base == FREE_SEED0:
        write_doc(text, {af: reports[af][1] for af in airframes})


def write_doc(tables_md: str, reports: dict[str, Any]) -> None:
    write_between_markers(DOC, "lightplane-eval", tables_md, reports,
                          "# Light-aircraft evaluation of the airspeed pipeline\n\n")


if __name__ == "__main__":
    main()
