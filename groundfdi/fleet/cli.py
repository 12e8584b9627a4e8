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


def _logs(paths: list[str]) -> list[Path]:
    from .run import find_fleet_logs

    logs = [p.resolve() for p in find_fleet_logs(paths)]  # workers elsewhere need no working directory
    if not logs:
        raise FileNotFoundError(f"no .tlog under {' '.join(paths)}")
    return logs


def _client(a: argparse.Namespace) -> Any:
    try:
        from .engine import open_client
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
