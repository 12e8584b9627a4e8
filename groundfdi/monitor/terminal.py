"""The monitor at a terminal: its config with a fallback, and the run loop (signals, the
dashboard or headless output, a clean stop)."""

from __future__ import annotations

import asyncio
import contextlib
import signal
from typing import Any

from rich.console import Console

STATUS_S = 10.0  # headless: how often a link's drop counters are printed, when they changed
STATE_S = 1.0  # headless: how often the links' states are looked at


async def _status_lines(mon: Any, console: Console) -> None:
    """Headless: a line when a link's state changes (a tcp server gone, connected again; looked at
    every ``STATE_S``), and one per link whose drops changed in the last ``STATUS_S``."""
    loop = asyncio.get_running_loop()
    last: dict[int, int] = {}
    state = {i: lk.state for i, lk in enumerate(mon.links)}
    next_drops = loop.time() + STATUS_S
    while True:
        await asyncio.sleep(min(STATE_S, STATUS_S))
        for i, lk in enumerate(mon.links):
            if lk.state != state[i]:
                console.print(f"{lk.url}: {lk.state or 'connected again'}", highlight=False)
                state[i] = lk.state
        if loop.time() < next_drops:
            continue
        next_drops += STATUS_S
        for i, lk in enumerate(mon.links):
            c = lk.counters
            if c.dropped != last.get(i, 0):
                console.print(f"{lk.describe()}: {c.summary()}", highlight=False)
            last[i] = c.dropped


def load_config(path: str | None) -> Any:
    from ..profile import MonitorConfig, ProfileError, find_config, load_monitor_config

    if path:
        return load_monitor_config(path)
    try:
        return load_monitor_config(find_config("monitor"))
    except ProfileError:
        return MonitorConfig()


async def run_monitor(mon: Any, dashboard: bool, duration: float | None, console: Console,
                      extra: Any = None) -> int:
    """Start ``mon``, run it (with the dashboard unless headless) until Ctrl-C, SIGTERM,
    ``q`` or ``duration``; always stop it cleanly. Returns 130 after Ctrl-C (the shell's
    convention for SIGINT), else 0 (SIGTERM is a service's normal stop)."""
    stop = asyncio.Event()
    interrupted: list[bool] = []
    loop = asyncio.get_running_loop()

    def on_sigint() -> None:
        interrupted.append(True)
        stop.set()

    with contextlib.suppress(NotImplementedError, RuntimeError):
        loop.add_signal_handler(signal.SIGINT, on_sigint)
        loop.add_signal_handler(signal.SIGTERM, stop.set)
    await mon.start()
    if not dashboard:
        links = ", ".join(("listening on " if l.kind in ("udpin", "tcpin") else "connected to ") + l.describe()
                          for l in mon.links)
        console.print(f"groundfdi monitor: {links}; "
                      f"alarm log {mon.log.path if mon.log else '(none)'}"
                      + (f"; recording {mon.recorder.path}" if mon.recorder else ""), highlight=False)
        for lk in mon.links:
            if lk.rcvbuf:
                console.print(f"{lk.describe()}: receive buffer {lk.rcvbuf / 2**20:.1f} MiB granted by the kernel",
                              highlight=False)
        mon.on_new_aircraft(lambda ac: console.print(
            f"sys{ac.sysid}: new aircraft, profile {ac.profile.name}", highlight=False))
    try:
        if dashboard:
            from .dashboard import run_dashboard

            await run_dashboard(mon, stop, duration, console=console)
        else:
            status = asyncio.create_task(_status_lines(mon, console))
            try:
                await mon.run(stop, duration)
            finally:
                status.cancel()
    finally:
        await mon.stop()
        if extra is not None:
            await extra()
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.remove_signal_handler(signal.SIGINT)
            loop.remove_signal_handler(signal.SIGTERM)
    if not dashboard:
        s = mon.stats
        console.print(f"stopped: {s.processed} messages, {len(mon.router.aircraft)} aircraft, "
                      f"{s.statustext_sent} STATUSTEXT sent", highlight=False)
        for lk in mon.links:
            console.print(f"  {lk.describe()}: {lk.counters.summary()}", highlight=False)
    return 130 if interrupted else 0
