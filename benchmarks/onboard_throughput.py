"""Onboard-log replay throughput: groundfdi replay of a .bin / .ulg vs the bare DFReader / pyulog
parse of the same file, in the same run.

    python benchmarks/onboard_throughput.py [--minutes 30] [--repeat 3] [--before DIR] [--update-docs]

Writes the engine airframe's simulated flight (banshee_nominal, repeated end to end with the
boot clock running on, to ``--minutes``) as a DataFlash and a ULog file, then times, best of
``--repeat``:

- baseline: DataFlash ``DFReader_binary(path)`` and ``recv_msg()`` to the end; ULog
  ``pyulog.ULog(path, topics)`` with the topics groundfdi's table maps (``message_name_filter_list``:
  what groundfdi's reader asks pyulog for, and the parse a user reading the same data would do: the
  goal's baseline), and ``pyulog.ULog(path)`` (every topic; on these simulated files the same
  topics, on a real PX4 log many more);
- groundfdi, health only: ``replay(path, airframe=<the engine profile with only health>)``:
  reading, the mapping table, decimation, the aircraft's bookkeeping, health and alarms;
- groundfdi, full profile: ``replay(path, airframe="banshee")`` (health and airspeed).

``--before DIR``: the same two replays with the code of a checkout at DIR (``git archive main | tar
-x -C DIR``), in a subprocess with ``PYTHONPATH=DIR``, best of ``--repeat`` too: before and after in
the same run, on the same files.

Goal: the health-only replay within 1.5x of the bare parse, in CPU time (``time.process_time``: the
machine is shared; wall times beside it). The full profile's replays are timed best of 2 for CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from replay_throughput import best_of, health_profile  # noqa: E402

from groundfdi.replay import replay  # noqa: E402
from groundfdi.sim import simulate  # noqa: E402
from groundfdi.sim.onboard_logs import tlog_to_onboard  # noqa: E402
from groundfdi.telemetry.tlog import tlog_records  # noqa: E402


def dfreader_parse(path: Path) -> int:
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(path), zero_time_base=True)
    n = 0
    while r.recv_msg() is not None:
        n += 1
    r.close()
    return n


def pyulog_parse(path: Path) -> int:
    """The mapped topics (as groundfdi's reader reads them)."""
    from pyulog import ULog

    from groundfdi.telemetry.ulog import COMPUTED, TABLE

    return sum(len(d.data["timestamp"]) for d in ULog(str(path), sorted(set(TABLE) | set(COMPUTED))).data_list)


def pyulog_parse_all(path: Path) -> int:
    from pyulog import ULog

    return sum(len(d.data["timestamp"]) for d in ULog(str(path)).data_list)


#: run in a checkout's own interpreter path: its replay of LOG (health profile, then banshee), best of N
BEFORE = """
import json, sys, time
from groundfdi.replay import replay
log, prof, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
out = {}
for key, af in (("health", prof), ("full", "banshee")):
    best = cpu = float("inf")
    for _ in range(n if key == "health" else min(2, n)):
        t0, c0 = time.perf_counter(), time.process_time()
        r = replay(log, airframe=af)
        best, cpu = min(best, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    out[key], out[key + "_cpu"] = best, cpu
print(json.dumps(out))
"""


def cpu_best_of(n: int, fn) -> float:
    """The least CPU time (``time.process_time``) of ``n`` calls: steadier than wall time on a shared,
    loaded machine."""
    best = float("inf")
    for _ in range(n):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def before_times(checkout: Path, log: Path, prof: str, repeat: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    out = subprocess.run([sys.executable, "-c", BEFORE, str(log), prof, str(repeat)], cwd=checkout, env=env,
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def long_tlog(tmp: Path, minutes: float) -> Path:
    """banshee_nominal end to end until ``minutes``; each copy's record and boot times shifted on."""
    one, _ = simulate("banshee_nominal", tmp / "one.tlog")
    recs = tlog_records(one)
    span = recs[-1][0] - recs[0][0] + 0.04
    copies = max(1, int(round(minutes * 60 / span)))
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    parser = mavlink2.MAVLink(None)
    out = bytearray()
    for k in range(copies):
        shift = k * span
        for t, frame in recs:
            m = parser.decode(bytearray(frame))
            for fld, scale in (("time_boot_ms", 1e3), ("time_usec", 1e6)):
                if hasattr(m, fld) and getattr(m, fld):
                    setattr(m, fld, int(getattr(m, fld) + shift * scale))
            mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
            mav.seq = m.get_seq()
            out += struct.pack(">Q", int(round((t + shift) * 1e6))) + bytes(m.pack(mav))
    p = tmp / "long.tlog"
    p.write_bytes(bytes(out))
    return p


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--before", type=Path, default=None, help="a checkout to time the same replays with")
    ap.add_argument("--update-docs", action="store_true")
    a = ap.parse_args()
    lines = []
    ratios: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        tl = long_tlog(tmp, a.minutes)
        prof = str(health_profile(tmp))
        for kind, suf, parse, what in (("dataflash", ".bin", dfreader_parse, "DFReader recv_msg to the end"),
                                       ("ulog", ".ulg", pyulog_parse, "pyulog.ULog(path, mapped topics)")):
            log = tlog_to_onboard(tl, tmp / f"long{suf}", kind, 1)
            t_base, n = best_of(a.repeat, lambda log=log, parse=parse: parse(log))
            t_health, res = best_of(a.repeat, lambda log=log: replay(log, airframe=prof))
            t_full, res_full = best_of(a.repeat, lambda log=log: replay(log, airframe="banshee"))
            c_base = cpu_best_of(a.repeat, lambda log=log, parse=parse: parse(log))
            c_health = cpu_best_of(a.repeat, lambda log=log: replay(log, airframe=prof))
            c_full = cpu_best_of(min(2, a.repeat), lambda log=log: replay(log, airframe="banshee"))
            dur = res.report["duration_s"]
            ratios[kind] = c_health / c_base
            fed = res.report["read_stats"].get("consumed", res.report["messages"])
            per_sample = c_health / max(1, res.report["messages"]) * 1e6
            alarms = sum(1 for e in res_full.events if e["state"] == "raised" and e["severity"] != "info")
            lines += [
                f"- {kind} ({suf}): {dur / 60:.0f} min, {n} records, {log.stat().st_size / 1e6:.1f} MB; "
                f"bare parse ({what}) {t_base:.2f} s, CPU {c_base:.2f} s",
                f"  - replay, health only: {t_health:.2f} s, {dur / t_health:.0f}x real time, "
                f"{t_health / t_base:.2f}x the parse; CPU time {c_health:.2f} s, **{c_health / c_base:.2f}x the "
                "parse's** (goal <= 1.5)",
                f"  - replay, full profile (health + airspeed): {t_full:.2f} s, {dur / t_full:.0f}x real time, "
                f"{t_full / t_base:.2f}x the parse; CPU {c_full:.2f} s = {c_full / c_base:.2f}x; alarms: {alarms}",
                f"  - health only: {res.report['messages']} samples after thinning, {fed} of them fed to the "
                f"aircraft (what a step reads); {per_sample:.1f} µs CPU a sample, reading included",
            ]
            if kind == "ulog":
                t_all, _ = best_of(a.repeat, lambda log=log: pyulog_parse_all(log))
                c_all = cpu_best_of(a.repeat, lambda log=log: pyulog_parse_all(log))
                lines.append(f"  - against pyulog.ULog(path) (every topic: here the same ones): {t_all:.2f} s, "
                             f"CPU {c_all:.2f} s; health only {c_health / c_all:.2f}x it (CPU), full profile "
                             f"{c_full / c_all:.2f}x")
            if a.before is not None:
                b = before_times(a.before, log, prof, a.repeat)
                lines.append(f"  - before (`{a.before.name}`, same files, same run): health only {b['health']:.2f} s, "
                             f"CPU {b['health_cpu']:.2f} s = **{b['health_cpu'] / c_base:.2f}x the parse's**; full "
                             f"profile {b['full']:.2f} s, CPU {b['full_cpu']:.2f} s = {b['full_cpu'] / c_base:.2f}x")
    lines.append(f"- health-only replay, CPU: {ratios['dataflash']:.2f}x DFReader's parse, {ratios['ulog']:.2f}x "
                 "pyulog's (pyulog parses each topic into arrays at once; DFReader builds one object per record, "
                 "which groundfdi's DataFlash reader skips: it unpacks the mapped messages from DFReader's index)")
    lines.append("- the ULog goal's baseline is pyulog's parse of the topics groundfdi maps "
                 "(`message_name_filter_list`): what groundfdi's reader asks pyulog for, and the parse a user "
                 "reading the same data would do; a real PX4 log carries many more topics, whose full parse "
                 "takes longer and would flatter the ratio (on these simulated files both parses read the same "
                 "topics). The health-only replay steps its pipeline about once a second (the steps that "
                 "change no alarm are skipped: docs/telemetry.md); the full profile's time is the airspeed "
                 "pipeline's steps at the pitot's 25 Hz (its maths, unchanged here)")
    lines.append(f"- machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
                 f"best of {a.repeat}; load average {os.getloadavg()[0]:.1f} at the end (2 cores: wall times "
                 "of a loaded machine vary by tens of per cent, CPU times less)")
    print("\n".join(lines))
    if a.update_docs:
        from _docs import update_section

        update_section("onboard-log replay throughput (issue 16)", "\n".join(lines),
                       "python benchmarks/onboard_throughput.py --update-docs"
                       + (f" --before {a.before}" if a.before is not None else ""))


if __name__ == "__main__":
    main()
