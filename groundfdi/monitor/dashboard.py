"""The operator's dashboard (rich): aircraft, link health, signals, tests, alarms.

``Dashboard(monitor)`` is a rich renderable that reads the monitor's state
when it is rendered; ``run_dashboard`` shows it in a full-screen ``Live``
refreshed from the asyncio loop itself (``auto_refresh=False``: no second
thread ever reads state the loop is changing; a sharded monitor's frame is
drawn in a thread from a copy the loop made, ``snapshot.MonitorView``, so the
loop goes on forwarding packets meanwhile) and reads single keys:

- ``a``: acknowledge every listed alarm (silences the bell; logged);
- ``1``-``9``: acknowledge that alarm of the list;
- ``q``: quit (as Ctrl-C).

Two layouts from the terminal size: *compact* (below 120x40, readable at
80x24): one row per aircraft and the alarm list cut to the rows left;
*detailed*: a panel per aircraft (link rates per message, signals, every test
statistic against its threshold, estimator state) beside the alarm list and
the recent events. Either way an unacknowledged active alarm puts a red
banner on top and rings the terminal bell every few seconds until
acknowledged; a cleared but unacknowledged alarm stays listed.

What is shown of a pipeline comes from its own hooks (``Pipeline.display``:
its estimates beside the measurements; ``state_text``: its estimator's state),
its statistics against their ``thresholds``, and its rate gate (``views``);
the dashboard names no pipeline.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import sys
from collections.abc import Iterator
from typing import Any

from rich.console import Console, ConsoleOptions, Group, RenderResult
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from ..sinks import headline
from .board import AlarmEntry
from .render_budget import RenderBudget
from .snapshot import MonitorView
from .views import STYLE_ALARM, STYLE_LOST, AircraftView, fmt_clock, fmt_estimate

BELL_EVERY_S = 3.0
PANEL_MIN_LINES = 9  # an aircraft panel's fewest lines: borders, link (3), status, a signal, a test
TABLE_ROW_MIN_LINES = 2  # an aircraft's fewest lines in the table: its id and its status
#: the interpreter's thread switch interval while a sharded monitor's frame is drawn in a thread: the
#: loop waits at most this long for the interpreter at each system call it makes meanwhile (5 ms default)
DRAW_SWITCH_S = 0.0005
STYLE_CLEARED = "bold black on yellow"


# ---------------------------------------------------------------------- the renderable
class Dashboard:
    """Renders the monitor's state at the console's size (see the module docstring)."""

    def __init__(self, mon: Any) -> None:
        self.mon = mon

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        width = options.max_width
        height = options.height or console.size.height
        mon = self.mon
        now = mon.clock()
        views = [AircraftView(mon, mon.router.aircraft[s], now) for s in sorted(mon.router.aircraft)]
        detailed = width >= 120 and height >= 40
        top: list[Any] = [self._header(now, width), self._banner()]
        if mon.warnings:
            top.append(Text(f"warning: {mon.warnings[-1]}", style="yellow", no_wrap=True, overflow="ellipsis"))
        for lk in mon.links:  # what each link dropped, by class (``ingest``), once it dropped anything
            if lk.counters.dropped:
                top.append(Text(f"{lk.describe()}: {lk.counters.summary()}", style="yellow", no_wrap=True,
                                overflow="ellipsis"))
        footer = Text("[a] acknowledge all  [1-9] acknowledge one  [q] quit", style="dim", no_wrap=True,
                      overflow="ellipsis")
        opts = options.update(width=width, height=None)

        def lines(r: Any) -> int:
            return len(console.render_lines(r, opts, pad=False))

        fixed = sum(lines(r) for r in top) + 1  # + footer
        n_alarms = len(mon.board.visible())
        alarm_rows = min(max(n_alarms, 1), 5) + 1  # the alarm list keeps room for 5 rows and its header
        budget = max(1, height - fixed - alarm_rows)
        # the richest aircraft view that fits: panels, a table, one line each (cut if need be)
        # (a layout that cannot fit, from the fewest lines it takes, is not rendered to find out: with
        # many aircraft that measuring was most of a frame's cost)
        body: Any = None
        per_row = max(1, min(len(views), width // 66))
        if detailed and -(-len(views) // per_row) * PANEL_MIN_LINES > budget:
            detailed = False
        if detailed:
            body = self._aircraft_panels(views, width)
            if lines(body) > budget:
                body, detailed = None, False
        if body is None and TABLE_ROW_MIN_LINES * len(views) <= budget:
            body = self._aircraft_table(views)
            if lines(body) > budget:
                body = None
        if body is None:
            body = self._aircraft_lines(views, budget)
        left = max(2, height - fixed - lines(body))
        if detailed:
            alarms = self._alarm_table(left // 2 + 2 if mon.board.recent else left, width)
            a_lines = lines(alarms)
            events = self._events_table(left - a_lines)
            out: list[Any] = [*top, body, alarms]
            if events is not None:
                out.append(events)
            out.append(footer)
        else:
            out = [*top, body, self._alarm_table(left, width), footer]
        yield Group(*out)

    # ------------------------------------------------------------------ parts
    def _header(self, now: float, width: int) -> Text:
        mon = self.mon
        up = now - mon.t0
        msgs = sum(lk.counters.messages for lk in mon.links)
        dropped = sum(lk.counters.dropped for lk in mon.links)
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append(" groundfdi ", style="bold white on blue")
        t.append(f" {fmt_clock(now)}  up {int(up // 3600)}:{int(up % 3600 // 60):02d}:{int(up % 60):02d}  "
                 f"{len(mon.router.aircraft)} aircraft  {msgs} msgs")
        if dropped:
            t.append(f"  dropped {dropped}", style="yellow")
        if width >= 120:
            t.append("  links: " + ", ".join(lk.describe() for lk in mon.links), style="dim")
        return t

    def _banner(self) -> Any:
        board = self.mon.board
        vis = board.visible()
        unack_active = [e for e in vis if e.active and not e.acknowledged]
        if unack_active:
            e = unack_active[0]
            more = f"  (+{len(unack_active) - 1} more)" if len(unack_active) > 1 else ""
            return Text(f" ALARM  {e.text}{more}  - press a to acknowledge ", style=STYLE_ALARM + " blink",
                        no_wrap=True, overflow="ellipsis")
        cleared = [e for e in vis if not e.active and not e.acknowledged]
        if cleared:
            return Text(f" CLEARED, NOT ACKNOWLEDGED  {cleared[0].text} ", style=STYLE_CLEARED, no_wrap=True,
                        overflow="ellipsis")
        active = [e for e in vis if e.active]
        if active:
            return Text(f" {len(active)} active alarm(s), acknowledged ", style="bold red", no_wrap=True)
        lost = [s for s in sorted(self.mon.lost)]
        if lost:
            return Text(" LINK LOST: " + " ".join(f"sys{s}" for s in lost) + " ", style=STYLE_LOST, no_wrap=True)
        if not self.mon.router.aircraft:
            return Text(" waiting for telemetry ... ", style="bold black on cyan", no_wrap=True)
        return Text(" no active alarms ", style="bold black on green", no_wrap=True)

    def _aircraft_table(self, views: list[AircraftView]) -> Table:
        tb = Table(expand=True, padding=(0, 1), show_edge=False, box=None, header_style="bold")
        tb.add_column("aircraft", ratio=2, no_wrap=True, overflow="ellipsis")
        tb.add_column("link", ratio=2, no_wrap=True)
        tb.add_column("signals", ratio=3)
        tb.add_column("tests", ratio=4)
        for v in views:
            head = Text(f"sys{v.sysid} ", style="bold")
            head.append(v.airframe)
            head.append("\n")
            head.append_text(v.status_text())
            link = v.link_text()
            if not v.lost:
                link.append(f"\n{v.silent:.1f}s ago", style="dim")
            sig = Text("\n".join(f"{k} {val}" for k, val in v.signals()[:3]))
            tests = Text()
            for name, parts in v.tests():
                if name == "health" and len(parts) == 1 and parts[0].plain == "ok":
                    continue
                if tests.plain:
                    tests.append("\n")
                tests.append(f"{name}: ", style="bold")
                for j, p in enumerate(parts):
                    if j:
                        tests.append(" ")
                    tests.append_text(p)
            tb.add_row(head, link, sig, tests)
        if not views:
            tb.add_row(Text("-"), Text("-"), Text("no aircraft heard yet"), Text(""))
        return tb

    def _aircraft_lines(self, views: list[AircraftView], rows: int) -> Table:
        """One line per aircraft, most urgent first (alarm, link lost), cut to ``rows``."""
        def rank(v: AircraftView) -> tuple[int, int]:
            unack = any(not a.acknowledged for a in v.alarms)
            return (0 if unack else 1 if v.alarms else 2 if v.lost else 3, v.sysid)

        order = sorted(views, key=rank)
        tb = Table(expand=True, padding=(0, 1), show_edge=False, box=None, show_header=False)
        tb.add_column(no_wrap=True, width=14, overflow="ellipsis")
        tb.add_column(no_wrap=True, width=16)
        tb.add_column(no_wrap=True, ratio=1, overflow="ellipsis")
        room = max(1, rows)
        shown = order if len(order) <= room else order[:room - 1]
        for v in shown:
            head = Text(f"sys{v.sysid} ", style="bold")
            head.append(v.airframe)
            tests = Text()
            tests.append_text(v.status_text())
            for name, parts in v.tests():
                over = [p for p in parts if p.style == "bold red"]
                if over:
                    tests.append(f" {name}: ")
                    tests.append_text(over[0])
            tb.add_row(head, v.link_text(), tests)
        if len(order) > len(shown):
            tb.add_row(Text(f"+{len(order) - len(shown)} more", style="dim"), "",
                       Text("(a larger terminal shows every aircraft)", style="dim"))
        return tb

    def _aircraft_panels(self, views: list[AircraftView], width: int) -> Any:
        if not views:
            return Panel(Text("no aircraft heard yet"), title="aircraft")
        per_row = max(1, min(len(views), width // 66))
        grid = Table.grid(expand=True, padding=(0, 1))
        for _ in range(per_row):
            grid.add_column(ratio=1)
        cells = [self._panel(v) for v in views]
        for i in range(0, len(cells), per_row):
            row = cells[i:i + per_row]
            row += [Text("")] * (per_row - len(row))
            grid.add_row(*row)
        return grid

    def _panel(self, v: AircraftView) -> Panel:
        tb = Table.grid(padding=(0, 1))
        tb.add_column(style="dim", no_wrap=True)
        tb.add_column()
        link = v.link_text()
        if not v.lost:
            link.append(f"  heard {v.silent:.1f}s ago", style="dim")
        tb.add_row("link", link)
        c = v.ac.link
        tb.add_row("", Text(v.rates(), style="dim", overflow="fold"))
        tb.add_row("", Text(f"dup {c.duplicates} ooo {c.out_of_order} reboots {c.reboots} "
                            f"rejected {sum(v.ac.sig.rejected.values())}", style="dim"))
        if v.request:
            tb.add_row("requests", Text(v.request, style="yellow" if "not delivered" in v.request else "dim"))
        tb.add_row("status", v.status_text())
        for k, val in v.signals():
            tb.add_row(k, val)
        for name, parts in v.tests():
            t = Text()
            for j, p in enumerate(parts):
                if j:
                    t.append("  ")
                t.append_text(p)
            tb.add_row(name, t)
        title = f"sys{v.sysid} {v.airframe}" + (f" - {v.name}" if v.name else "")
        style = "red" if v.alarms else ("yellow" if v.lost else "blue")
        return Panel(tb, title=title, title_align="left", border_style=style)

    def _alarm_table(self, rows: int, width: int) -> Table:
        board = self.mon.board
        vis = board.visible()
        wide = width >= 100
        tb = Table(expand=True, padding=(0, 1), box=None, header_style="bold", show_edge=False)
        tb.add_column("#", width=2, no_wrap=True)
        tb.add_column("time", width=8, no_wrap=True)
        tb.add_column("alarm", ratio=4, min_width=30, no_wrap=True, overflow="ellipsis")
        if wide:
            tb.add_column("estimate", ratio=3, no_wrap=True, overflow="ellipsis")
        tb.add_column("state", width=13, no_wrap=True)
        room = max(1, rows - 1)
        shown = vis[:room] if len(vis) <= room else vis[:room - 1]
        blank = [""] * (5 if wide else 4)
        for i, e in enumerate(shown, 1):
            cells = [str(i), fmt_clock(e.raised_unix), e.text] + ([fmt_estimate(e.estimate)] if wide else [])
            tb.add_row(*cells, e.status, style=_alarm_style(e))
        if len(vis) > len(shown):
            tb.add_row("", "", Text(f"... {len(vis) - len(shown)} more", style="dim"), *blank[3:])
        if not vis:
            tb.add_row("", "", Text("no alarms", style="green"), *blank[3:])
        return tb

    def _events_table(self, rows: int) -> Table | None:
        recent = list(self.mon.board.recent)
        if rows < 3 or not recent:
            return None
        tb = Table(expand=True, padding=(0, 1), box=None, title="recent events", title_justify="left",
                   title_style="bold", show_header=False, show_edge=False)
        tb.add_column(width=8, no_wrap=True)
        tb.add_column(ratio=1, no_wrap=True, overflow="ellipsis")
        for unix, ev in recent[-(rows - 1):][::-1]:
            st = {"critical": "red", "warning": "yellow"}.get(ev.severity, "dim") if ev.state == "raised" else "green"
            state, fault, msg = headline(ev)
            tb.add_row(fmt_clock(unix), Text(f"sys{ev.sysid} {ev.pipeline}/{fault} {state}: {msg}", style=st))
        return tb


def _alarm_style(e: AlarmEntry) -> str:
    if e.active and not e.acknowledged:
        return STYLE_ALARM if e.severity == "critical" else STYLE_CLEARED
    if e.active:
        return "bold red" if e.severity == "critical" else "yellow"
    return "yellow" if not e.acknowledged else "dim"


# ---------------------------------------------------------------------- the live loop
def handle_key(mon: Any, key: str, stop: asyncio.Event) -> None:
    if key in ("a", "A"):
        mon.acknowledge(None)
    elif key.isdigit() and key != "0":
        mon.acknowledge(int(key))
    elif key in ("q", "Q"):
        stop.set()


async def run_dashboard(mon: Any, stop: asyncio.Event, duration: float | None = None,
                        console: Console | None = None) -> None:
    """Full-screen dashboard until ``stop`` (or ``duration``); keys as in the module docstring."""
    from rich.live import Live


    console = console or Console()
    loop = asyncio.get_running_loop()
    end = None if duration is None else loop.time() + duration
    dash = Dashboard(mon)
    budget = RenderBudget()
    sharded = getattr(mon, "pool", None) is not None
    switch = sys.getswitchinterval()
    if sharded:
        sys.setswitchinterval(DRAW_SWITCH_S)
    last_bell = -math.inf
    with cbreak_stdin() as tty, Live(dash, console=console, auto_refresh=False, screen=True,
                                      redirect_stdout=True, redirect_stderr=True) as live:
        if tty:
            fd = sys.stdin.fileno()

            def on_key() -> None:
                with contextlib.suppress(OSError):
                    data = os.read(fd, 64).decode("utf-8", "replace")  # unbuffered: no key waits
                    for key in data:
                        handle_key(mon, key, stop)
                    if data and not sharded:
                        budget.draw(live, dash)

            loop.add_reader(fd, on_key)
        try:
            while not stop.is_set() and (end is None or loop.time() < end):
                behind = mon.backlog() > 0 or any(l.burst for l in mon.links)
                if sharded:  # a copy drawn in a thread: the loop goes on forwarding packets meanwhile
                    wait = await asyncio.to_thread(budget.frame, live, Dashboard(MonitorView.of(mon)), behind)
                else:
                    wait = budget.frame(live, dash, behind=behind)
                if mon.board.ringing and loop.time() - last_bell >= BELL_EVERY_S:
                    console.bell()
                    last_bell = loop.time()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), wait)
        finally:
            sys.setswitchinterval(switch)
            mon.stats.frames = budget.stats
            if tty:
                loop.remove_reader(sys.stdin.fileno())


@contextlib.contextmanager
def cbreak_stdin() -> Iterator[bool]:
    """Single-key input from a terminal (restored on exit); yields whether it is one."""
    if not sys.stdin.isatty():
        yield False
        return
    import termios
    import tty

    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield True
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)
