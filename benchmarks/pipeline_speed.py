"""Per-sample cost of the airdata and elevons pipelines against pymavlink's parse, in one run.

    python benchmarks/pipeline_speed.py [--update-docs]

Runs ``airdata_speed.py`` and ``elevons_speed.py`` (their own tables, captured) and, in the
same process before and after, pymavlink's raw parse of each pipeline's replay log
(``mavutil.mavlink_connection(log)`` + ``recv_msg()``), so each step time can be stated as
a ratio against the cost of parsing the telemetry that feeds it: messages per pipeline step
x µs per parsed message.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import time
from pathlib import Path

from pymavlink import mavutil

HERE = Path(__file__).resolve().parent
LOGS = HERE.parent / "replay_logs"
sys.path.insert(0, str(HERE))


def parse_cost(log: Path, trigger: str) -> tuple[float, float]:
    """(µs per message, messages per ``trigger`` message) of pymavlink's parse of ``log``."""
    best = float("inf")
    n = k = 0
    for _ in range(3):
        conn = mavutil.mavlink_connection(str(log), dialect="ardupilotmega")
        n = k = 0
        t0 = time.perf_counter()
        while (m := conn.recv_msg()) is not None:
            n += 1
            k += m.get_type() == trigger
        best = min(best, time.perf_counter() - t0)
        conn.close()
    return best / n * 1e6, n / max(k, 1)


def run(mod_name: str, argv: list[str]) -> str:
    mod = __import__(mod_name)
    out = io.StringIO()
    old = sys.argv
    sys.argv = [mod_name, *argv]
    try:
        with contextlib.redirect_stdout(out):
            mod.main()
    finally:
        sys.argv = old
    return out.getvalue()


def step_us(table: str, row: str) -> float:
    for line in table.splitlines():
        if line.startswith(f"| {row}"):
            return float(line.split("|")[2].strip().split()[0])
    raise ValueError(f"no row {row!r} in\n{table}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--update-docs", action="store_true")
    a = ap.parse_args()
    ad_log, el_log = LOGS / "airdata_table1.tlog", LOGS / "vireo_nominal.tlog"
    ad_parse0, ad_per = parse_cost(ad_log, "HIGHRES_IMU")
    el_parse0, el_per = parse_cost(el_log, "ATTITUDE")
    ad = run("airdata_speed", [])
    el = run("elevons_speed", ["--no-write"])
    ad_parse1, _ = parse_cost(ad_log, "HIGHRES_IMU")
    el_parse1, _ = parse_cost(el_log, "ATTITUDE")
    ad_parse, el_parse = (ad_parse0 + ad_parse1) / 2, (el_parse0 + el_parse1) / 2
    ad_step = step_us(ad, "whole pipeline step")
    ad_filter = step_us(ad, "filter step, RTS-UKF")
    el_step = step_us(el, "whole pipeline step")
    el_bank = step_us(el, "MMAE bank step")
    lines = [
        "### airdata (issue 4): ATS-UKF at 100 Hz",
        "",
        ad.strip(),
        "",
        f"- pymavlink parse of `replay_logs/airdata_table1.tlog`: {ad_parse:.1f} µs per message, "
        f"{ad_per:.1f} messages per IMU sample, so {ad_parse * ad_per:.0f} µs of parsing per step",
        f"- **whole pipeline step / parsing its telemetry: {ad_step / (ad_parse * ad_per):.2f}**; "
        f"slowest filter step (RTS-UKF) {ad_filter:.0f} µs (target <= 150 µs)",
        "",
        "### elevons (issue 5): MMAE bank and method A at 92 Hz",
        "",
        el.strip(),
        "",
        f"- pymavlink parse of `replay_logs/vireo_nominal.tlog`: {el_parse:.1f} µs per message, "
        f"{el_per:.1f} messages per ATTITUDE sample, so {el_parse * el_per:.0f} µs of parsing per step",
        f"- **bank step / parsing its telemetry: {el_bank / (el_parse * el_per):.2f}; whole pipeline step: "
        f"{el_step / (el_parse * el_per):.2f}** (bank target <= 100 µs)",
    ]
    text = "\n".join(lines)
    print(text)
    if a.update_docs:
        from _docs import update_section

        update_section("pipeline steps against pymavlink's parse (issues 4, 5)", text,
                       "python benchmarks/pipeline_speed.py --update-docs")


if __name__ == "__main__":
    main()
