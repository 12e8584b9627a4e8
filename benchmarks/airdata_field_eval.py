"""Evaluation of the ``airdata`` pipeline on flights unlike its own (issue 17, item 3).

    python benchmarks/airdata_field_eval.py [--out out/airdata_field] [--airframes a,b,c]
        [--setting paper,calibrated,adaptive|all] [--kinds "T1 V bias +2 m/s,..."] [--procs 2] [--no-doc]

The truth is the light-aircraft simulator (``groundfdi.sim.lightplane`` with ``vanes=True``,
``lightplane_vanes``): point-mass flight with lift, drag, side force and a weathercocking yaw
offset, Dryden-like gusts acting through them (MIL-F-8785C none / very light / light /
moderate), vanes on a wing-tip boom with position error, up-wash, alignment, a first-order
response, noise and resolution, a lagged pitot with position error, a lagged and vibrating
IMU; a TECS autopilot flies take-off, climb and a square pattern with altitude and speed
changes between the legs; telemetry at 50 Hz. None of it is the pipeline's kinematic model.

1. simulate (seeded, cached under --out keyed by the simulator's source): per airframe three
   fault-free calibration flights of 15 min (very light, light, light; seeds 200+); held-out
   fault-free flights of 15 min (seeds 2000+) over the airframes in none / very light / light
   (and, reported apart, moderate) turbulence, every other one with a 4 s telemetry drop-out at
   450 s (a reconnect); one fault per held-out fault flight (onset 200 s, after take-off, climb
   and the first turns; seeds 2100+) for every kind of ``CATALOGUE``, airframe and turbulence
   class very light / light;
2. ``groundfdi calibrate --pipeline airdata`` per airframe on its calibration logs (the CLI, as
   a user runs it), from the user-style profile ``benchmarks/airdata_field/profiles/NAME.toml``;
3. replay every held-out log (``groundfdi.replay``: decoder, router, alarm manager) with the
   calibrated profile and/or the profile as written (the paper's thresholds) and score it:
   detected (a raised alarm of the right sensor in [onset, end + 2 s]), isolated (no alarm of
   another air-data sensor in that window), delay (raise - onset), false alarms (every raised
   air-data fault alarm outside the fault windows, per hour of flight).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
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

from groundfdi.sim import T0_UNIX  # noqa: E402
from groundfdi.sim import lightplane as lp  # noqa: E402
from groundfdi.telemetry.encode import MavEmitter, TlogWriter  # noqa: E402

PROFILES = ROOT / "benchmarks" / "airdata_field" / "profiles"
DOC = ROOT / "docs" / "airdata.md"
AIRFRAMES = ("trainer440", "highwing600", "trainer750", "tourer1030")
FREE_S, FAULT_S, ONSET = 900.0, 270.0, 200.0
CAL_SEED0, FREE_SEED0, FAULT_SEED0 = 200, 2000, 2100
GAP = (450.0, 454.0)  # s, the telemetry drop-out of every other fault-free flight
GRACE_S = 2.0  # s after a fault's end in which its own alarm still counts as a detection
SENSOR = {"airspeed": "airspeed_sensor", "aoa": "aoa_sensor", "ssa": "sideslip_sensor"}
DEG = math.pi / 180.0
#: name -> (fault, sensor, kind, the paper's delay allowance [s]: biases and oscillations
#: "instantaneously", drifts later; the airdata simulator's DETECT_WITHIN_S)
CATALOGUE: dict[str, tuple[lp.Fault, str, str, float]] = {
    "T1 V bias +2 m/s": (lp.Fault("step", ONSET, 2.0, t_end=ONSET + 10), "airspeed", "bias", 2.0),
    "T1 AoA drift 0.01 rad/s": (lp.Fault("aoa_drift", ONSET, 0.1, rate=0.01, t_end=ONSET + 10), "aoa", "drift", 6.0),
    "T1 SSA osc 2 deg 0.5 Hz": (lp.Fault("ssa_osc", ONSET, -2 * DEG, tau=2.0, t_end=ONSET + 10), "ssa",
                                "oscillatory", 3.0),
    "T2 V osc 2 m/s 0.5 Hz": (lp.Fault("airspeed_osc", ONSET, 2.0, tau=2.0, t_end=ONSET + 10), "airspeed",
                              "oscillatory", 3.0),
    "T2 V drift -0.2 m/s^2": (lp.Fault("ramp", ONSET, -2.0, rate=0.2, t_end=ONSET + 10), "airspeed", "drift", 6.0),
    "T2 AoA bias -2 deg": (lp.Fault("aoa_bias", ONSET, -2 * DEG, t_end=ONSET + 10), "aoa", "bias", 2.0),
    "T2 SSA drift -0.01 rad/s": (lp.Fault("ssa_drift", ONSET, -0.1, rate=0.01, t_end=ONSET + 10), "ssa",
                                 "drift", 6.0),
    "V bias +1 m/s": (lp.Fault("step", ONSET, 1.0, t_end=ONSET + 10), "airspeed", "bias", 2.0),
    "AoA bias +1 deg": (lp.Fault("aoa_bias", ONSET, 1 * DEG, t_end=ONSET + 10), "aoa", "bias", 2.0),
    "SSA bias +1 deg": (lp.Fault("ssa_bias", ONSET, 1 * DEG, t_end=ONSET + 10), "ssa", "bias", 2.0),
    "AoA bias +3 deg to the end": (lp.Fault("aoa_bias", ONSET, 3 * DEG), "aoa", "bias", 2.0),
}
SETTINGS = ("paper", "calibrated", "adaptive", "synthetic")
FREE_TURB = ("none", "very_light", "light", "light")  # cycled over the fault-free held-out flights


def sim_key() -> str:
    """Hash of the simulator's source: a changed model never reuses cached logs."""
    h = hashlib.sha256()
    for name in ("lightplane.py", "lightplane_airframes.py", "lightplane_telemetry.py", "lightplane_vanes.py",
                 "banshee.py"):
        h.update((ROOT / "groundfdi" / "sim" / name).read_bytes())
    return h.hexdigest()[:10]


@dataclasses.dataclass(frozen=True)
class Job:
    path: str
    airframe: str
    seed: int
    turbulence: str
    kind: str = ""  # CATALOGUE name, "" fault-free
    gap: bool = False
    duration_s: float = FREE_S


def flight(j: Job) -> lp.Flight:
    faults = (CATALOGUE[j.kind][0],) if j.kind else ()
    fl = lp.seeded_flight(j.airframe, j.seed, j.duration_s, faults)
    return dataclasses.replace(fl, vanes=True, telemetry_hz=50, turbulence=j.turbulence)


def make_log(j: Job) -> tuple[str, float | None]:
    """Simulate ``j`` into its .tlog (cached); the drop-out removes every record in ``GAP``."""
    p = Path(j.path)
    meta = p.with_suffix(".json")
    if p.is_file() and meta.is_file():
        return j.path, json.loads(meta.read_text()).get("crash_t")
    fl = flight(j)
    rec = lp.run(fl)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("wb") as fh:
        w = TlogWriter(fh)

        def sink(t: float, data: bytes) -> None:
            if not (j.gap and GAP[0] <= t - T0_UNIX < GAP[1]):
                w(t, data)

        lp.emit(rec, MavEmitter(sink, sysid=fl.sysid, compid=1))
    meta.write_text(json.dumps({"crash_t": rec.crash_t, "wind": fl.wind_speed}))
    return j.path, rec.crash_t


def calibrate(job: tuple[str, list[str], str, str, bool]) -> tuple[str, str]:
    """`groundfdi calibrate --pipeline airdata` (the CLI, as a user runs it) from the user-style
    profile, with ``adapt_thresholds`` switched on for the settings ``adaptive`` and ``synthetic``,
    and ``synthetic_angles`` for ``synthetic``; (profile, report)."""
    from groundfdi.profile.edit import set_values

    airframe, logs, out, setting, reuse = job
    if reuse and Path(out).is_file():
        return out, f"(calibrated profile {out} reused)"
    src = PROFILES / f"{airframe}.toml"
    switches = {"adaptive": {"pipelines.airdata.adapt_thresholds": True},
                "synthetic": {"pipelines.airdata.adapt_thresholds": True,
                              "pipelines.airdata.synthetic_angles": True}}.get(setting)
    if switches:
        src = set_values(src, Path(out).with_suffix(".start.toml"), switches,
                         f"the {setting} setting of benchmarks/airdata_field_eval.py")
    cmd = [sys.executable, "-m", "groundfdi.cli", "calibrate", *logs, "--pipeline", "airdata",
           "--profile", str(src), "--out", out]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "COLUMNS": "200"})
    if r.returncode != 0:
        raise SystemExit(f"calibrate {airframe} failed: {r.stderr.strip() or r.stdout.strip()}")
    return out, r.stdout


@dataclasses.dataclass
class Result:
    job: Job
    setting: str
    hours: float
    detected_s: float | None = None  # delay of the right sensor's alarm
    kind_right: bool = False
    isolated: bool = False
    false_alarms: list[str] = dataclasses.field(default_factory=list)
    causes: list[str] = dataclasses.field(default_factory=list)  # flight phase of each false alarm


#: flight phases a false alarm is put down to (``cause``), in this order of precedence
CAUSES = ("ground / lift-off", "roll in or out", "pull-up / push-over", "gusts (none of these)")


def cause(tr: dict[str, Any], t: float) -> str:
    """The flight phase in the 3 s before an alarm at ``t``, from the simulator's truth: on the ground
    or within 10 s of lift-off, rolling (bank rate > 5 deg/s), changing the flight path (flight-path
    rate > 1 deg/s), else the gusts."""
    import numpy as np

    tt = tr["t"]
    w = (tt >= t - 3.0) & (tt <= t)
    if not w.any():
        return CAUSES[3]
    air = np.flatnonzero(tr["on_ground"] == 0)
    lift_off = tt[air[0]] if air.size else math.inf
    if tr["on_ground"][w].any() or t < lift_off + 10.0:
        return CAUSES[0]
    dt = float(tt[1] - tt[0])
    if np.abs(np.diff(np.degrees(tr["bank"][w]))).max(initial=0.0) / dt > 5.0:
        return CAUSES[1]
    if np.abs(np.diff(np.degrees(tr["gamma"][w]))).max(initial=0.0) / dt > 1.0:
        return CAUSES[2]
    return CAUSES[3]


def replay_score(arg: tuple[Job, str, str]) -> Result:
    from groundfdi.replay import replay

    j, setting, profile = arg
    res = replay(j.path, airframe=profile)
    out = Result(j, setting, res.report["duration_s"] / 3600.0)
    raised = [e for e in res.events if e["pipeline"] == "airdata" and e["state"] == "raised"
              and e["fault"] in SENSOR.values()]
    lo = hi = math.inf
    if j.kind:
        f, sensor, kind, _ = CATALOGUE[j.kind]
        lo, hi = f.t_start, (f.t_end if f.t_end is not None else math.inf) + GRACE_S
        inside = [e for e in raised if lo <= e["t"] < hi]
        mine = [e for e in inside if e["fault"] == SENSOR[sensor]]
        if mine:
            out.detected_s = mine[0]["t"] - lo
            out.kind_right = mine[0].get("estimate", {}).get("kind") == kind
        out.isolated = bool(mine) and all(e["fault"] == SENSOR[sensor] for e in inside)
    false = [e for e in raised if not lo <= e["t"] < hi]
    out.false_alarms = [f"{e['fault'].split('_')[0]} {e['t']:.0f} s" for e in false]
    if false:
        tr = lp.run(flight(j)).truth
        out.causes = [cause(tr, e["t"]) for e in false]
    return out


def _fmt_delays(d: list[float]) -> str:
    if not d:
        return "-"
    d = sorted(d)
    return f"{d[len(d) // 2]:.1f} ({d[-1]:.1f})"


def tables(results: list[Result], setting: str) -> list[str]:
    rs = [r for r in results if r.setting == setting]
    free = [r for r in rs if not r.job.kind]
    out = [f"#### {setting}", "", "Fault-free held-out flights (15 min each; take-off, climb, pattern; "
           f"every other one with a {GAP[1] - GAP[0]:.0f} s telemetry drop-out), and the "
           f"{ONSET:.0f} s before the onset of each fault flight:", "",
           "| turbulence | flights | hours | false alarms | per hour | + fault flights before onset: hours | "
           "false alarms | per hour |", "|---|---|---|---|---|---|---|---|"]
    for turb in ("none", "very_light", "light", "moderate"):
        ff = [r for r in free if r.job.turbulence == turb]
        pre = [r for r in rs if r.job.kind and r.job.turbulence == turb]
        if not ff and not pre:
            continue
        h = sum(r.hours for r in ff)
        n = sum(len(r.false_alarms) for r in ff)
        hp = len(pre) * ONSET / 3600.0
        npre = sum(sum(1 for a in r.false_alarms if float(a.split()[1]) < ONSET) for r in pre)
        out.append(f"| {turb} | {len(ff)} | {h:.2f} | {n} | {n / h if h else 0:.1f} | {hp:.2f} | {npre} | "
                   f"{npre / hp if hp else 0:.1f} |")
    out += ["", f"Fault flights (one fault each, onset {ONSET:.0f} s, 10 s long unless 'to the end'); detected = an "
            "alarm of the right sensor between the onset and 2 s after the end, isolated = and no other air-data "
            "alarm then; delay median (max) over the detected; 'in time' = within the paper's allowance "
            "(bias, oscillation 2-3 s, drift 6 s):", "",
            "| fault | turbulence | detected | isolated | kind right | delay [s] | in time |",
            "|---|---|---|---|---|---|---|"]
    for kind in CATALOGUE:
        for turb in ("very_light", "light"):
            ss = [r for r in rs if r.job.kind == kind and r.job.turbulence == turb]
            if not ss:
                continue
            det = [r.detected_s for r in ss if r.detected_s is not None]
            allow = CATALOGUE[kind][3]
            out.append(f"| {kind} | {turb} | {len(det)}/{len(ss)} | {sum(r.isolated for r in ss)}/{len(ss)} | "
                       f"{sum(r.kind_right for r in ss)}/{len(ss)} | {_fmt_delays(det)} | "
                       f"{sum(d <= allow for d in det)}/{len(ss)} |")
    out += ["", "False alarms by sensor and by the flight phase in the 3 s before them (simulator truth):", "",
            "| sensor | " + " | ".join(CAUSES) + " |", "|---|" + "---|" * len(CAUSES)]
    for sensor in ("airspeed", "aoa", "sideslip"):
        row = [sum(1 for r in rs for a, c in zip(r.false_alarms, r.causes, strict=True)
                   if a.startswith(sensor) and c == k) for k in CAUSES]
        out.append(f"| {sensor} | " + " | ".join(str(n) for n in row) + " |")
    fa = [f"- {r.job.airframe} {r.job.turbulence} {r.job.kind or 'fault-free'} (seed {r.job.seed}): "
          f"{', '.join(r.false_alarms[:8])}{' ...' if len(r.false_alarms) > 8 else ''}" for r in rs if r.false_alarms]
    if fa:
        out += ["", "<details><summary>false alarms per flight</summary>", "", *fa, "", "</details>"]
    return out + [""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "airdata_field"), help="cache and work directory")
    ap.add_argument("--airframes", default="highwing600,trainer750,tourer1030")
    ap.add_argument("--free-flights", type=int, default=8, help="fault-free held-out flights of 15 min "
                    "(none / very light / light / light, cycled), plus one in moderate turbulence per airframe")
    ap.add_argument("--kinds", default=",".join(CATALOGUE), help="comma-separated catalogue names")
    ap.add_argument("--setting", default="all", help="comma-separated: paper (the profile as written: the "
                    "paper's thresholds), calibrated (fixed T fitted by calibrate), adaptive (T + k I^2 fitted by "
                    "calibrate), or all")
    ap.add_argument("--fault-turbulence", default="very_light,light", help="turbulence classes of the fault flights")
    ap.add_argument("--moderate", action=argparse.BooleanOptionalAction, default=True,
                    help="one fault-free flight in moderate turbulence per airframe")
    ap.add_argument("--reuse-calibration", action="store_true",
                    help="use calibrated profiles already in the work directory (same code only!)")
    ap.add_argument("--seed-base", type=int, default=FREE_SEED0, help="first seed of the held-out flights "
                    f"(fault-free from it, fault flights from it + {FAULT_SEED0 - FREE_SEED0}); another base "
                    "gives tuning flights apart from the held-out ones (the calibration flights stay)")
    ap.add_argument("--procs", type=int, default=2, choices=(1, 2))
    ap.add_argument("--no-doc", action="store_true", help="print only, do not write docs/airdata.md")
    a = ap.parse_args()
    t0 = time.perf_counter()
    airframes = [x for x in a.airframes.split(",") if x]
    kinds = [x for x in a.kinds.split(",") if x]
    bad = [x for x in airframes if x not in AIRFRAMES] + [x for x in kinds if x not in CATALOGUE]
    if bad:
        raise SystemExit(f"unknown airframe or fault kind: {', '.join(bad)}")
    work = Path(a.out) / sim_key()
    logs = work / "logs"
    cal: dict[str, list[Job]] = {}
    for i, af in enumerate(airframes):
        for k, turb in enumerate(("very_light", "light", "light")):
            seed = CAL_SEED0 + 10 * i + k
            cal.setdefault(af, []).append(Job(str(logs / f"cal_{af}_{seed}.tlog"), af, seed, turb))
    held: list[Job] = []
    free0, fault0 = a.seed_base, a.seed_base + FAULT_SEED0 - FREE_SEED0
    for j in range(a.free_flights):
        af, seed, turb = airframes[j % len(airframes)], free0 + j, FREE_TURB[j % len(FREE_TURB)]
        held.append(Job(str(logs / f"free_{af}_{turb}_{seed}.tlog"), af, seed, turb, gap=j % 2 == 1))
    for i, af in enumerate(airframes if a.moderate else ()):
        seed = free0 + 90 + i
        held.append(Job(str(logs / f"free_{af}_moderate_{seed}.tlog"), af, seed, "moderate"))
    for n, kind in enumerate(kinds):
        for i, af in enumerate(airframes):
            for k, turb in enumerate(("very_light", "light")):
                if turb not in a.fault_turbulence.split(","):
                    continue
                seed = fault0 + 10 * n + 2 * i + k
                slug = "".join(c if c.isalnum() else "_" for c in kind)
                held.append(Job(str(logs / f"fault_{af}_{turb}_{slug}_{seed}.tlog"), af, seed, turb, kind,
                                duration_s=FAULT_S))
    settings = SETTINGS if a.setting == "all" else tuple(x for x in a.setting.split(",") if x)
    if not settings or set(settings) - set(SETTINGS):
        raise SystemExit(f"--setting: {a.setting!r}; known: {', '.join(SETTINGS)}, all")
    fitted = [s for s in settings if s != "paper"]
    cal_jobs = [j for af in airframes for j in cal[af]] if fitted else []
    with Pool(a.procs) as pool:
        crashed = {p: t for p, t in pool.map(make_log, cal_jobs + held, chunksize=1) if t is not None}
        print(f"{len(cal_jobs)} calibration and {len(held)} held-out logs in {logs} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        profiles = {("paper", af): str(PROFILES / f"{af}.toml") for af in airframes}
        reports: dict[str, str] = {}
        cj = [(af, [j.path for j in cal[af]], str(work / f"{af}.{s}.toml"), s, a.reuse_calibration)
              for s in fitted for af in airframes]
        for (af, _, prof, s, _), (_, rep) in zip(cj, pool.map(calibrate, cj, chunksize=1), strict=True):
            profiles[(s, af)], reports[f"{af} ({s})"] = prof, rep
        if cj:
            print(f"calibrated ({time.perf_counter() - t0:.0f} s)", flush=True)
        rjobs = [(j, s, profiles[(s, j.airframe)]) for s in settings for j in held]
        results = pool.map(replay_score, rjobs, chunksize=1)
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                         cwd=ROOT).stdout.strip()
    cmd = "python benchmarks/airdata_field_eval.py " + " ".join(sys.argv[1:])
    head = [f"Command: `{cmd.strip()}`; pipeline at commit `{rev}`; simulator `{work.name}`; airframes "
            f"{', '.join(airframes)}; {len(cal_jobs)} calibration flights (3 x 15 min per airframe: very light, "
            f"light, light), {sum(1 for j in held if not j.kind)} fault-free held-out flights, "
            f"{sum(1 for j in held if j.kind)} fault flights; wall time {time.perf_counter() - t0:.0f} s with "
            f"{a.procs} processes.", ""]
    if crashed:
        head += ["Logs that end early (the aircraft hit the ground): " + "; ".join(f"{p} at {t:.0f} s"
                                                                                   for p, t in crashed.items()), ""]
    body = [line for s in settings for line in tables(results, s)]
    text = "\n".join(head + body)
    print(text)
    for af, rep in reports.items():
        print(f"--- calibration {af}\n{rep}")
    if not a.no_doc:
        write_doc(text, reports)


def write_doc(tables_md: str, reports: dict[str, Any]) -> None:
    write_between_markers(DOC, "airdata_field_eval", tables_md, reports, "")


if __name__ == "__main__":
    main()
