"""A link's drops by class where the operator sees them: a dashboard line per link that dropped
anything, the headless start line (receive buffer granted), status line and exit summary."""

from __future__ import annotations

import asyncio
from io import StringIO
from pathlib import Path

from rich.console import Console
from test_monitor import _render, health_only_config

from groundfdi.monitor import terminal
from groundfdi.monitor.daemon import Monitor


def _dropping(mon: Monitor) -> None:
    link = mon.links[0]
    for d in (b"\x00" * 30, b"\xfd\x05", b"junk"):  # three junk datagrams
        link.feed_datagram(d, ("127.0.0.1", 9), 1.0)


def test_the_dashboard_shows_each_links_drops_by_class(tmp_path: Path) -> None:
    mon = Monitor(health_only_config(tmp_path), ["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"], [], None)
    assert "dropped" not in _render(mon)
    _dropping(mon)
    text = _render(mon)
    assert "udpin:127.0.0.1:0: 0 msgs, dropped 3: junk 3" in text
    assert text.count("msgs, dropped") == 1  # the link that dropped nothing has no line


def test_headless_prints_the_buffer_the_drops_and_a_summary_on_exit(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(terminal, "STATUS_S", 0.05)
    mon = Monitor(health_only_config(tmp_path), ["udpin:127.0.0.1:0"], [], None)
    con = Console(file=StringIO(), width=200, record=True)

    async def main() -> int:
        asyncio.get_running_loop().call_later(0.1, _dropping, mon)
        return await terminal.run_monitor(mon, dashboard=False, duration=0.4, console=con)

    assert asyncio.run(main()) == 0
    lines = con.export_text().splitlines()
    name = mon.links[0].describe()
    assert any(ln.startswith(f"{name}: receive buffer ") and "MiB granted by the kernel" in ln for ln in lines)
    status = [ln for ln in lines if ln == f"{name}: 0 msgs, dropped 3: junk 3"]
    assert len(status) == 1  # printed once when the drops changed, not again while they stay
    assert lines[-1] == f"  {name}: 0 msgs, dropped 3: junk 3" and lines[-2].startswith("stopped: ")
