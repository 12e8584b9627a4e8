"""Does drawing the dashboard change the alarms? The demo with its dashboard against headless,
on a machine kept busy by burner processes (both cores), N runs each.

    python benchmarks/dashboard_load.py [--runs 10] [--fault-at 60] [--after 60] [--burners 2] [--update-docs]

Each run is `groundfdi demo` (three aircraft on loopback UDP, faults at --fault-at) for
fault_at + after seconds; with the dashboard it renders a real rich Live screen (200x60) into
an off-screen terminal. Reported per mode: runs in which each demo alarm was raised (the Banshee
pitot clog, the Citation airspeed bias, the Vireo right elevon), their delays after the fault,
counted on each aircraft's own boot clock, and the dashboard's frames and render time.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import multiprocessing as mp
import statistics
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console

sys.path.insert(0, str(Path(__file__).resolve().parent))

from groundfdi.monitor import demo  # noqa: E402
from groundfdi.sinks import read_jsonl  # noqa: E402

#: the demo's faults: (sysid, the alarms that report it; the first one raised counts)
EXPECTED = {"Banshee pitot clog": (1, ("airspeed_sensor", "airspeed_inconsistent")),
            "Citation airspeed bias": (2, ("airspeed_sensor",)),
            "Vireo right elevon": (3, ("right_elevon_stuck",))}


def _burn(stop: mp.Event) -> None:  # type: ignore[valid-type]
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x += 1


def boot_at_fault(fault_at: float) -> dict[int, float]:
    """Each demo aircraft's boot clock when its fault starts (delays are counted on the aircraft's
    own clock: the monitor's start-up time, longer with the dashboard, must not enter them)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    out = {}
    for sysid, _doc, _make in demo.DEMO_AIRCRAFT:
        parser = mavlink2.MAVLink(None)
        recs = demo.render_demo_aircraft(sysid, fault_at)
        for t, frame in recs:
            m = parser.decode(bytearray(frame))
            if m.get_type() == "ATTITUDE":  # flight time = record time - the first record's
                out[sysid] = m.time_boot_ms / 1e3 + fault_at - (t - recs[0][0])
                break
    return out


def one_run(dashboard: bool, fault_at: float, after: float, tmp: Path, k: int, boot0: dict[int, float]) -> dict:
    log = tmp / f"{'dash' if dashboard else 'head'}{k}.jsonl"
    box: list = []
    con = (Console(file=io.StringIO(), force_terminal=True, width=200, height=60) if dashboard
           else Console(file=io.StringIO()))
    asyncio.run(demo.run_demo(fault_at=fault_at, dashboard=dashboard, alarm_log=str(log),
                              duration=fault_at + after, on_monitor=box.append, console=con))
    ev = read_jsonl(log)
    out: dict = {"raised": {}, "bias": None}
    for e in ev:
        for name, (sysid, faults) in EXPECTED.items():
            if e["sysid"] == sysid and e["fault"] in faults and e["state"] == "raised" and name not in out["raised"]:
                out["raised"][name] = (e["time_boot_s"] - boot0[sysid], e["fault"])
        if e["sysid"] == 2 and e["fault"] == "airspeed_sensor" and e["state"] == "raised":
            out["bias"] = e.get("estimate", {}).get("magnitude")
    mon = box[0]
    fs = mon.stats.frames
    out["frames"] = None if fs is None else {"frames": fs.frames, "deferred": fs.deferred,
                                            "render_ms": fs.render_ms, "max_ms": 1e3 * fs.render_max_s}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--fault-at", type=float, default=60.0)
    ap.add_argument("--after", type=float, default=60.0)
    ap.add_argument("--burners", type=int, default=2)
    ap.add_argument("--update-docs", action="store_true")
    a = ap.parse_args()
    stop = mp.Event()
    burners = [mp.Process(target=_burn, args=(stop,), daemon=True) for _ in range(a.burners)]
    for b in burners:
        b.start()
    boot0 = boot_at_fault(a.fault_at)
    res: dict[str, list[dict]] = {"headless": [], "dashboard": []}
    t0 = time.time()
    try:
        with tempfile.TemporaryDirectory() as d:
            for k in range(a.runs):
                for mode in ("headless", "dashboard"):
                    r = one_run(mode == "dashboard", a.fault_at, a.after, Path(d), k, boot0)
                    res[mode].append(r)
                    print(mode, k, {x: (round(v[0], 1), v[1]) for x, v in r["raised"].items()}, r["frames"],
                          flush=True)
    finally:
        stop.set()
        for b in burners:
            b.join(2)
    lines = [f"{a.runs} runs per mode, faults at {a.fault_at:g} s, each run {a.fault_at + a.after:g} s, "
             f"{a.burners} burner processes; {time.time() - t0:.0f} s in all", "",
             "| mode | " + " | ".join(EXPECTED) + " | frames, deferred, render ms mean / max (medians) |",
             "|---|---|---|---|---|"]
    for mode, rs in res.items():
        cells = []
        for key in EXPECTED:
            d = [r["raised"][key][0] for r in rs if key in r["raised"]]
            cells.append(f"{len(d)}/{len(rs)}" + (f", {statistics.median(d):.1f} s" if d else ""))
        fr = [r["frames"] for r in rs if r["frames"]]
        frames = (f"{statistics.median(f['frames'] for f in fr):.0f}, "
                  f"{statistics.median(f['deferred'] for f in fr):.0f}, "
                  f"{statistics.median(f['render_ms'] for f in fr):.1f} / "
                  f"{statistics.median(f['max_ms'] for f in fr):.0f}") if fr else "-"
        lines.append(f"| {mode} | " + " | ".join(cells) + f" | {frames} |")
    body = "\n".join(lines)
    print(body)
    if a.update_docs:
        from _docs import update_section

        update_section("dashboard under load (issue 12 item 4)", body,
                       "python benchmarks/dashboard_load.py " + " ".join(sys.argv[1:]).replace("--update-docs", ""))


if __name__ == "__main__":
    main()
