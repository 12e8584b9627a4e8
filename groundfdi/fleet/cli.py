"""``groundfdi fleet check | calibrate | sweep``: the command line of the fleet runs."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.markup import escape


def _engine_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:8786); default: a "
                   "LocalCluster on this machine")
    g.add_argument("--workers", type=int, help="process workers of the LocalCluster (default: one per core)")


def _profile_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="monitor.toml: sysid -> profile (default: configs/monitor.toml)")
    p.add_argument("--airframe", help="one profile (name or path) for every aircraft")


def _validate(a: argparse.Namespace) -> None:
    """A bad --airframe or --config is a usage error (exit 2) before any task runs."""
    from ..profile import load_monitor_config, load_profile

    if a.airframe:
        load_profile(a.airframe)
    load_monitor_config(a.config)
    # a path goes to the workers absolute (they need not share the working directory); a name stays a name
    if a.airframe and Path(a.airframe).is_file():
        a.airframe = str(Path(a.airframe).resolve())
    if a.config:
        a.config = str(Path(a.config).resolve())


def _logs(paths: list[str]) -> list[Path]:
    from .run import find_fleet_logs

    logs = list(dict.fromkeys(p.resolve() for p in find_fleet_logs(paths)))  # workers need no working dir
    if not logs:
        raise FileNotFoundError(f"no .tlog under {' '.join(paths)}")
    return logs


def _client(a: argparse.Namespace) -> Any:
    from .engine import open_client

    try:
        import distributed  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as e:
        raise SystemExit(f"fleet: needs the fleet extra (pip install 'groundfdi[fleet]'): {e}") from None
    return open_client(a.scheduler, a.workers)


def cmd_fleet_check(a: argparse.Namespace) -> int:
    from .engine import close_client
    from .run import run_checks
    from .summary import aircraft_table, failed_logs, failure_lines, totals_table

    con = Console() if Console().is_terminal else Console(width=150)
    _validate(a)
    logs = _logs(a.paths)
    out = Path(a.out)
    client = _client(a)
    t0 = time.perf_counter()
    try:
        rows = run_checks(client, logs, out, a.airframe, a.config, resume=a.resume, console=con)
    finally:
        close_client(client)
    con.print(totals_table(rows, time.perf_counter() - t0))
    con.print(aircraft_table(rows))
    for line in failure_lines(rows):
        con.print(f"[bold red]FAIL[/] {escape(line)}", highlight=False, soft_wrap=True)
    con.print(f"wrote {out} ({len(rows)} rows)", highlight=False)
    return 1 if failed_logs(rows) else 0


def cmd_fleet_sweep(a: argparse.Namespace) -> int:
    from ..profile import load_monitor_config
    from .engine import close_client
    from .run import run_checks
    from .sweep import grid, parse_sets, plot_curve, profiles_in_use, score, score_table, validate

    con = Console() if Console().is_terminal else Console(width=150)
    _validate(a)
    variants = grid(parse_sets(a.set))
    validate(variants, profiles_in_use(a.airframe, load_monitor_config(a.config)))
    logs = _logs(a.paths)
    out = Path(a.out)
    con.print(f"{len(variants)} variant(s) x {len(logs)} log(s)", highlight=False)
    client = _client(a)
    try:
        rows = run_checks(client, logs, out, a.airframe, a.config, variants=variants, resume=a.resume, console=con)
    finally:
        close_client(client)
    scores = score(rows, list(variants))
    con.print(score_table(scores))
    con.print(f"wrote {out} ({len(rows)} rows)", highlight=False)
    if a.plot:
        try:
            con.print(f"wrote {plot_curve(scores, a.plot)}", highlight=False)
        except ImportError:
            raise SystemExit("fleet sweep --plot needs matplotlib (pip install 'groundfdi[plot]')") from None
    return 0


def cmd_fleet_calibrate(a: argparse.Namespace) -> int:
    from ..calibrate import calibration_job, check_logs
    from .engine import close_client, cluster_mapper, fleet_progress

    fn, src, out = calibration_job(a.pipeline, a.profile, a.out, "fleet calibrate")
    logs = _logs(a.paths)
    err = Console(stderr=True)
    client = _client(a)
    try:
        with fleet_progress(err) as prog:
            mapper = cluster_mapper(client, prog)
            _hours, lines = check_logs(logs, a.pfa_per_hour, mapper)
            for line in lines:
                prog.console.print(escape(line), highlight=False, soft_wrap=True)
            text = fn(logs, src, out, a.pfa_per_hour, mapper=mapper)
    finally:
        close_client(client)
    Console().print(escape(text), highlight=False, soft_wrap=True)  # whole lines: a log that greps them
    Console().print(f"wrote {out}", highlight=False, soft_wrap=True)
    return 0


def add_commands(sub: Any) -> None:
    f = sub.add_parser("fleet", help="check, calibrate or sweep over many logs on Dask (the fleet extra)")
    fs = f.add_subparsers(dest="fleet_cmd", required=True)

    c = fs.add_parser("check", help="replay every log (with its truth check where it has one), rows to Parquet")
    c.add_argument("paths", nargs="+", help=".tlog files or directories (searched recursively)")
    _profile_args(c)
    _engine_args(c)
    c.add_argument("--out", default="fleet.parquet", help="Parquet output, one row per (log, aircraft)")
    c.add_argument("--resume", action="store_true", help="skip the logs already in --out")
    c.set_defaults(fn=cmd_fleet_check)

    k = fs.add_parser("calibrate", help="calibrate's fits as map-reduce: per-log statistics on the workers, "
                      "pooled fits here")
    k.add_argument("paths", nargs="+", help="fault-free .tlog files or directories (searched recursively)")
    k.add_argument("--pipeline", required=True)
    k.add_argument("--profile", required=True, help="profile to start from (name or path)")
    k.add_argument("--out", help="calibrated profile to write (default NAME.calibrated.toml)")
    k.add_argument("--pfa-per-hour", type=float, default=0.01, help="target false alarms per flight hour")
    _engine_args(k)
    k.set_defaults(fn=cmd_fleet_calibrate)

    w = fs.add_parser("sweep", help="a grid of profile variants over the logs: detection rate, delays, false "
                      "alarms per flight hour")
    w.add_argument("paths", nargs="+", help=".tlog files or directories (searched recursively)")
    w.add_argument("--set", action="append", required=True, metavar="KEY=V1,V2,...",
                   help="profile key and its values, e.g. pipelines.airspeed.level_k=1.4,1.6,1.8 (repeat for a grid)")
    _profile_args(w)
    _engine_args(w)
    w.add_argument("--out", default="sweep.parquet", help="Parquet output, one row per (variant, log, aircraft)")
    w.add_argument("--plot", help="PNG of false alarms per hour against detection delay, one point per variant")
    w.add_argument("--resume", action="store_true", help="skip the (variant, log) already in --out")
    w.set_defaults(fn=cmd_fleet_sweep)
