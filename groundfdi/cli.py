"""The ``groundfdi`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console
from rich.markup import escape  # messages say "[m/s]", "[airframe]": text, not markup

from .errors import NoRecordsError
from .profile import ProfileError


def _console() -> Console:
    return Console(stderr=True)


def _error(msg: str) -> None:
    """One line on stderr, never wrapped (a log that greps it gets the whole message)."""
    _console().print(f"[bold red]error:[/] {escape(msg)}", highlight=False, soft_wrap=True)


def cmd_replay(a: argparse.Namespace) -> int:
    from .replay import replay, write_report
    from .sinks import ConsoleSink, JsonlAlarmLog

    con = _console()
    sinks = [] if a.quiet else [ConsoleSink(con)]
    log = None
    if a.alarm_log:
        log = JsonlAlarmLog(a.alarm_log)
        sinks.append(log)
    size = Path(a.log).stat().st_size if Path(a.log).is_file() else 0
    show = size > 0 and con.is_terminal and not a.quiet  # transient: a short replay's bar just flashes
    if show:
        from rich.progress import BarColumn, Progress, TimeRemainingColumn

        from .telemetry.onboard import sniff

        est = max(1, size // (24 if sniff(a.log) else 45))  # ~45 bytes a tlog record, ~24 an onboard sample
        with Progress("[progress.description]{task.description}", BarColumn(), TimeRemainingColumn(),
                      console=con, transient=True) as prog:
            task = prog.add_task(Path(a.log).name, total=est)
            res = replay(a.log, airframe=a.airframe, config=a.config, record_series=bool(a.plot),
                         sinks=sinks, progress=lambda n: prog.update(task, completed=n))
    else:
        res = replay(a.log, airframe=a.airframe, config=a.config, record_series=bool(a.plot), sinks=sinks)
    if log:
        log.close()
    rep = res.report
    for w in rep["warnings"]:
        con.print(f"[yellow]warning:[/] {w}")
    if a.report:
        write_report(rep, a.report)
    if a.plot:
        from .plot import plot_replay

        plot_replay(res, a.plot)
    rs = rep["read_stats"]
    bad = sum(rs.get(k, 0) for k in ("bad_crc", "unknown_msgid", "truncated_tail", "bad_records", "unreadable_tail"))
    ob = rep.get("onboard")
    if ob and not a.quiet:
        con.print(f"{ob['format']} log ({ob['autopilot']}{': ' + ob['vehicle'] if ob['vehicle'] else ''}); "
                  f"{len(ob['signals'])} signals from {len({v.split('.')[0] for v in ob['signals'].values()})} "
                  "messages (the report's onboard.signals)", highlight=False)
    n_alarms = sum(1 for e in res.events if e["state"] == "raised" and e["severity"] != "info")
    con.print(
        f"{rep['messages']} messages, {rep['duration_s']:.0f} s of flight in {rep['wall_s']:.2f} s "
        f"({rep['realtime_factor']:.0f}x real time); {len(rep['aircraft'])} aircraft, {n_alarms} alarms"
        + (f"; skipped {bad} bad records, {rs.get('skipped_bytes', 0)} bytes" if bad or rs.get("skipped_bytes")
           else ""),
        highlight=False,
    )
    return 0


def cmd_check(a: argparse.Namespace) -> int:
    from .check import check_log, find_logs, junit_xml, results_table
    from .profile import load_monitor_config, load_profile

    con = Console() if Console().is_terminal else Console(width=150)
    # a bad --airframe or --config is a usage error (exit 2), not a failed check of every log
    if a.airframe:
        load_profile(a.airframe)
    load_monitor_config(a.config)
    logs = find_logs(a.target)
    if not logs:
        con.print(f"no logs with truth files under {a.target}")
        return 1
    results = [check_log(p, airframe=a.airframe, config=a.config) for p in logs]
    con.print(results_table(results))
    for r in results:
        if r.error:  # the table cuts it; here it is whole
            con.print(f"[bold red]error:[/] {escape(r.log)}: {escape(r.error)}", highlight=False, soft_wrap=True)
    if a.junit:
        Path(a.junit).write_text(junit_xml(results))
    failed = [r for r in results if not r.passed]
    con.print(f"{len(results) - len(failed)} passed, {len(failed)} failed", highlight=False)
    return 1 if failed else 0


def cmd_simulate(a: argparse.Namespace) -> int:
    from .sim import load_scenarios, simulate

    scen = load_scenarios()
    con = Console()
    if a.list or (a.scenario is None and not a.all):
        for name in sorted(scen):
            con.print(f"{name:34s} {scen[name].doc}", highlight=False)
        return 0
    if a.all:
        out_dir = Path(a.out_dir or "replay_logs")
        manifest = out_dir / "MANIFEST"
        names = sorted(scen)
        if manifest.is_file():
            names = [ln.split("#")[0].strip() for ln in manifest.read_text().splitlines()]
            names = [n for n in names if n]
        for name in names:  # NAME: its .tlog; NAME.bin / NAME.ulg: the same flight as an onboard log
            stem, dot, _ = name.partition(".")
            log, truth = simulate(stem, out_dir / (name if dot else f"{name}.tlog"), a.seed)
            con.print(f"{log} ({log.stat().st_size / 1e6:.2f} MB), {truth.name}", highlight=False)
        return 0
    if not a.out:
        raise SystemExit("simulate: --out PATH is required for one scenario")
    try:
        log, truth = simulate(a.scenario, a.out, a.seed, a.autopilot)
    except KeyError as e:
        raise SystemExit(f"simulate: {e.args[0]}") from None
    con.print(f"wrote {log} ({log.stat().st_size / 1e6:.2f} MB) and {truth}", highlight=False)
    return 0


def cmd_calibrate(a: argparse.Namespace) -> int:
    from .calibrate import calibration_job, check_logs

    fn, src, out = calibration_job(a.pipeline, a.profile, a.out, "calibrate")
    logs = [Path(x) for x in a.logs]
    _hours, lines = check_logs(logs, a.pfa_per_hour)
    for line in lines:
        _console().print(escape(line), highlight=False, soft_wrap=True)
    text = fn(logs, src, out, a.pfa_per_hour)
    Console().print(text, highlight=False)
    Console().print(f"wrote {out}")
    return 0


def cmd_profile_docs(a: argparse.Namespace) -> int:
    from .profile.docs import profile_reference

    text = profile_reference()
    if a.out:
        Path(a.out).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


def cmd_profile_check(a: argparse.Namespace) -> int:
    from .profile import load_profile

    p = load_profile(a.profile)
    Console().print(f"{p.path}: ok ({p.name}: pipelines {', '.join(p.run)})", highlight=False)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    ap = argparse.ArgumentParser(prog="groundfdi", description=__doc__)
    ap.add_argument("--version", action="version", version=f"groundfdi {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)

    r = sub.add_parser("replay", help="replay a .tlog (or any pymavlink source) through the pipelines")
    r.add_argument("log")
    r.add_argument("--config", help="monitor.toml: sysid -> profile (default: configs/monitor.toml)")
    r.add_argument("--airframe", help="profile name in configs/ or a profile path, for every aircraft")
    r.add_argument("--report", help="write the replay report (JSON) here")
    r.add_argument("--plot", help="write a PNG of the series that decided each pipeline's alarms, with their "
                   "thresholds (needs matplotlib)")
    r.add_argument("--alarm-log", help="append events to this JSONL file")
    r.add_argument("-q", "--quiet", action="store_true", help="no per-event lines")
    r.set_defaults(fn=cmd_replay)

    c = sub.add_parser("check", help="replay logs with NAME.truth.json beside them and compare")
    c.add_argument("target", help="a .tlog or a directory of them")
    c.add_argument("--config", help="monitor.toml (default: configs/monitor.toml)")
    c.add_argument("--airframe", help="one profile for every aircraft")
    c.add_argument("--junit", help="write JUnit XML here")
    c.set_defaults(fn=cmd_check)

    s = sub.add_parser("simulate", help="write a simulated flight (.tlog + truth)")
    s.add_argument("scenario", nargs="?")
    s.add_argument("--out", help="output path: NAME.tlog, or NAME.bin (DataFlash) / NAME.ulg (ULog) for the same "
                   "flight as an onboard log")
    s.add_argument("--seed", type=int)
    s.add_argument("--autopilot", choices=["ardupilot", "px4"],
                   help="give the log that autopilot's style: its message set and default radio rates, "
                        "GPS time 0 before a fix, parameter download and STATUSTEXT at connect")
    s.add_argument("--list", action="store_true", help="list the scenarios")
    s.add_argument("--all", action="store_true",
                   help="regenerate the logs listed in OUT_DIR/MANIFEST (default: every scenario)")
    s.add_argument("--out-dir", help="directory for --all (default replay_logs)")
    s.set_defaults(fn=cmd_simulate)

    k = sub.add_parser("calibrate", help="fit a pipeline's thresholds on fault-free logs")
    k.add_argument("logs", nargs="+")
    k.add_argument("--pipeline", required=True)
    k.add_argument("--profile", required=True, help="profile to start from (name or path)")
    k.add_argument("--out", help="calibrated profile to write (default NAME.calibrated.toml)")
    k.add_argument("--pfa-per-hour", type=float, default=0.01, help="target false alarms per flight hour")
    k.set_defaults(fn=cmd_calibrate)

    d = sub.add_parser("profile-docs", help="print (or --out) the profile reference")
    d.add_argument("--out")
    d.set_defaults(fn=cmd_profile_docs)

    v = sub.add_parser("profile-check", help="validate a profile")
    v.add_argument("profile")
    v.set_defaults(fn=cmd_profile_check)

    from .fleet import cli as fleet_cli  # imports Dask only when a fleet command runs

    fleet_cli.add_commands(sub)
    try:
        from .monitor import cli as monitor_cli  # the live monitor and the demo

        monitor_cli.add_commands(sub)
    except ImportError:
        pass
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    try:
        return int(a.fn(a) or 0)
    except NoRecordsError as e:
        _error(str(e))
        return 1
    except ProfileError as e:
        _console().print(f"[bold red]profile error:[/] {escape(str(e))}", highlight=False, soft_wrap=True)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError) as e:
        _error(f"{e.filename}: {e.strerror}" if e.filename else str(e))
        return 2
    except (KeyError, ValueError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        _error(str(msg))
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
