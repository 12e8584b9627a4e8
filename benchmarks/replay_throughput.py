"""Replay throughput: groundfdi replay (health pipeline) vs pymavlink's raw parse of the same log.

    python benchmarks/replay_throughput.py [--minutes 60] [--rate 25] [--update-docs]

Writes a 1-hour 25 Hz log of the engine airframe's contract messages (ATTITUDE,
VFR_HUD, HIGHRES_IMU at the rate; GPS_RAW_INT, GLOBAL_POSITION_INT, RPM at a
fifth of it; HEARTBEAT at 1 Hz), then times, in the same run, best of 3:

- baseline: ``mavutil.mavlink_connection(log)`` and ``recv_msg()`` until the end
  (pymavlink's own tlog parse, nothing else);
- groundfdi: ``replay(log, airframe="banshee")`` with only the ``health``
  pipeline running (decode, route, health, alarms).

The figure is the ratio groundfdi / baseline (target <= 1.3).
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from flightgen import Flight, write_flight  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from groundfdi.replay import replay  # noqa: E402
from groundfdi.telemetry.tlog import read_tlog  # noqa: E402


def pymavlink_parse(path: Path) -> int:
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    n = 0
    while conn.recv_msg() is not None:
        n += 1
    conn.close()
    return n


def health_profile(tmp: Path) -> Path:
    src = (ROOT / "configs" / "banshee.toml").read_text()
    lines = [ln for ln in src.splitlines() if not ln.startswith("run")]
    out = tmp / "banshee-health.toml"
    text = "\n".join(lines)
    # keep [airframe] / [telemetry], run only health
    text = text.split("[pipelines")[0] + '\n[pipelines]\nrun = ["health"]\n'
    out.write_text(text)
    return out


def best_of(n: int, fn) -> tuple[float, object]:
    best, val = float("inf"), None
    for _ in range(n):
        t0 = time.perf_counter()
        val = fn()
        best = min(best, time.perf_counter() - t0)
    return best, val


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=25.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--update-docs", action="store_true")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        log = write_flight(tmp / "hour.tlog", Flight(duration=a.minutes * 60, rate=a.rate, gcs_statustext=False))
        prof = health_profile(tmp)
        t_base, n_base = best_of(a.repeat, lambda: pymavlink_parse(log))
        t_read, _ = best_of(a.repeat, lambda: sum(1 for _ in read_tlog(log)))
        t_ours, res = best_of(a.repeat, lambda: replay(log, airframe=str(prof)))
        rep = res.report
        ratio = t_ours / t_base
        lines = [
            f"- log: {a.minutes:.0f} min at {a.rate:.0f} Hz, {n_base} messages, {log.stat().st_size / 1e6:.1f} MB",
            f"- pymavlink raw parse: {t_base:.2f} s ({t_base / n_base * 1e6:.1f} µs/message)",
            f"- groundfdi replay, health pipeline: {t_ours:.2f} s ({t_ours / n_base * 1e6:.1f} µs/message), "
            f"{rep['duration_s'] / t_ours:.0f}x real time",
            f"- groundfdi's tlog reader alone (pymavlink `MAVLink.decode` per framed record): {t_read:.2f} s; "
            f"decode + routing + health + alarms add {(t_ours - t_read) / n_base * 1e6:.1f} µs/message",
            f"- **ratio groundfdi / pymavlink parse: {ratio:.2f}** (target <= 1.3)",
            f"- machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
            f"best of {a.repeat}",
        ]
        print("\n".join(lines))
        if a.update_docs:
            from _docs import update_section

            update_section("replay throughput (issue 2)", "\n".join(lines),
                           "python benchmarks/replay_throughput.py --update-docs")


if __name__ == "__main__":
    main()
