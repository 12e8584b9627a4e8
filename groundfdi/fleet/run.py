"""``fleet check`` (and the sweep's runs): one ``tasks.check_task`` per (variant, log) on the
cluster, rows written to the output as they come, ``--resume`` skipping what is there."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console

from . import store
from .engine import TaskFailed, fleet_progress, map_logs
from .tasks import check_task, error_rows

#: how often (seconds) the output is rewritten during a run
CHECKPOINT_S = 10.0


def find_fleet_logs(paths: Sequence[str | Path]) -> list[Path]:
    """The logs of ``paths`` in their order, once each: a file as named, a directory's ``*.tlog``
    (recursively, sorted); with or without a truth file beside them."""
    logs: dict[Path, None] = {}
    for p in map(Path, paths):
        if p.is_dir():
            logs.update(dict.fromkeys(sorted(p.rglob("*.tlog"))))
        elif p.is_file():
            logs[p] = None
        else:
            raise FileNotFoundError(f"{p}: no such log or directory")
    return list(logs)


def run_checks(client: Any, logs: Sequence[Path], out: Path | None, airframe: str | None = None,
               config: str | None = None, variants: dict[str, dict[str, Any]] | None = None,
               resume: bool = False, console: Console | None = None,
               task: Callable[..., list[dict[str, Any]]] = check_task) -> list[dict[str, Any]]:
    """Check every log under every variant (name -> profile overrides; default one, unnamed, of
    none) with ``task`` (``check_task``'s signature); returns all rows (those kept by ``resume``
    included), sorted, as written to ``out``."""
    variants = variants if variants is not None else {"": {}}
    rows: dict[tuple[str, str], list[dict[str, Any]]] = {}
    if resume and out is not None and out.is_file():
        for r in store.read_rows(out):
            rows.setdefault((r["variant"], r["log"]), []).append(r)
    jobs = [((name, str(log)), (str(log), airframe, config, values or None, name))
            for name, values in variants.items() for log in logs if (name, str(log)) not in rows]
    if console is not None and resume and rows:
        console.print(f"resume: {len(rows)} (variant, log) already in {out}, {len(jobs)} to run", highlight=False)
    last = time.monotonic()

    def flush() -> None:
        if out is not None:
            store.write_rows([r for rs in rows.values() for r in rs], out)

    with fleet_progress(console or Console(stderr=True)) as prog:
        try:
            for key, result in map_logs(client, task, jobs, prog):
                if isinstance(result, TaskFailed):
                    result = error_rows(key[1], result.message, key[0])
                rows[key] = result  # keyed: a task the scheduler re-ran is still one log's rows
                if time.monotonic() - last > CHECKPOINT_S:
                    flush()
                    last = time.monotonic()
        finally:
            flush()  # Ctrl-C or a lost scheduler: the logs done so far are kept for --resume
    return store.sort_rows(r for rs in rows.values() for r in rs)
