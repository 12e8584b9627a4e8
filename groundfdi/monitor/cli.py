"""``groundfdi monitor`` and ``groundfdi demo``."""

from __future__ import annotations

import argparse
import asyncio
from typing import Any

from rich.console import Console

DEFAULT_CONNECT = "udpin:127.0.0.1:14550"


def add_commands(sub: Any) -> None:
    """Add ``monitor`` and ``demo`` to the ``groundfdi`` subcommands."""
    m = sub.add_parser("monitor", help="live monitor: listen to aircraft, diagnose, alarm")
    m.add_argument("--connect", action="append", metavar="URL",
                   help="MAVLink link (repeatable): udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
                        f"tcpin:HOST:PORT, /dev/ttyUSB0[,BAUD] (default {DEFAULT_CONNECT})")
    m.add_argument("--config", help="monitor.toml (default: configs/monitor.toml)")
    m.add_argument("--alarm-log", help="append-only JSONL alarm log (default: the config's alarm_log)")
    m.add_argument("--statustext-out", action="append", metavar="URL",
                   help="also send STATUSTEXT alarms here (repeatable): udpout:HOST:PORT")
    m.add_argument("--no-dashboard", action="store_true", help="headless: events to stdout and the JSONL log")
    m.add_argument("--allow-remote", action="store_true",
                   help="allow listening on non-loopback addresses (default: loopback only)")
    m.add_argument("--request-rates", action="store_true", default=None,
                   help="ask each aircraft for the message rates its pipelines need (SET_MESSAGE_INTERVAL, "
                        "else REQUEST_DATA_STREAM; also the config's request_rates)")
    m.add_argument("--record", metavar="PATH",
                   help="write a .tlog of every packet accepted, at its reception time (default: next to the "
                        "alarm log, ALARMLOG-YYYYmmdd-HHMMSS.tlog)")
    m.add_argument("--no-record", action="store_true", help="do not write the .tlog")
    m.add_argument("--workers", type=_workers, metavar="N",
                   help="run the aircraft's pipelines in N worker processes (by system id; 0: in this process; "
                        "default: the config's workers, 0)")
    m.add_argument("--duration", type=float, help="stop after this many seconds (scripts, tests)")
    m.set_defaults(fn=cmd_monitor)

    d = sub.add_parser("demo", help="three simulated aircraft over loopback UDP, with the dashboard")
    d.add_argument("--port", type=int, default=0, help="UDP port of the monitor (default: a free one)")
    d.add_argument("--fault-at", type=float, default=60.0, help="seconds until the faults start")
    d.add_argument("--speed", type=float, default=1.0, help="time scale (2 = twice real time)")
    d.add_argument("--no-dashboard", action="store_true", help="headless demo (events to stdout)")
    d.add_argument("--alarm-log", help="JSONL alarm log (default: demo-alarms.jsonl in the state directory, "
                                        "$XDG_STATE_HOME/groundfdi or ~/.local/state/groundfdi)")
    d.add_argument("--statustext-out", action="append", metavar="URL",
                   help="also send STATUSTEXT to a ground station here: udpout:HOST:PORT")
    d.add_argument("--record", metavar="PATH", help="write a .tlog of every packet the monitor accepted")
    d.add_argument("--duration", type=float, help="stop after this many seconds")
    d.set_defaults(fn=cmd_demo)


def cmd_monitor(a: argparse.Namespace) -> int:
    from .daemon import Monitor
    from .record import default_record_path
    from .terminal import load_config, run_monitor

    cfg = load_config(a.config)
    connect = a.connect or [DEFAULT_CONNECT]
    out = Console() if a.no_dashboard else Console(stderr=True)
    alarm_log = a.alarm_log if a.alarm_log is not None else cfg.alarm_log
    record = None if a.no_record else a.record or (default_record_path(alarm_log) if alarm_log else None)
    mon = Monitor(cfg, connect, a.statustext_out if a.statustext_out else None, a.alarm_log,
                  allow_remote=a.allow_remote, sinks=_headless_sinks(out) if a.no_dashboard else (),
                  request_rates=a.request_rates, record=record, workers=a.workers, dashboard=not a.no_dashboard)
    try:
        return asyncio.run(run_monitor(mon, dashboard=not a.no_dashboard, duration=a.duration, console=out))
    except OSError as e:  # a port in use, a serial device that is not there
        Console(stderr=True).print(f"[bold red]error:[/] {e.strerror or e}", highlight=False, soft_wrap=True)
        return 2


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= 64:
        raise argparse.ArgumentTypeError(f"expected a number of worker processes 0-64, got {text!r}")
    return n


def _headless_sinks(console: Console) -> list[Any]:
    from ..sinks import ConsoleSink

    return [ConsoleSink(console)]


def cmd_demo(a: argparse.Namespace) -> int:
    from .demo import run_demo

    return asyncio.run(run_demo(port=a.port, fault_at=a.fault_at, speed=a.speed,
                                dashboard=not a.no_dashboard, alarm_log=a.alarm_log,
                                statustext_out=a.statustext_out or [], duration=a.duration,
                                record=a.record))
