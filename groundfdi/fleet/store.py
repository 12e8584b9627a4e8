"""The fleet output: one Parquet file of rows (``tasks.COLUMNS``), sorted by (variant, log, sysid).

Written whole to a scratch file beside the target and renamed over it, so the file on disk is
always a complete table: a run stopped half-way (Ctrl-C, a lost client) leaves the logs done so
far, which ``--resume`` then skips.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .tasks import COLUMNS


def _schema() -> Any:
    import pyarrow as pa

    return pa.schema([(name, pa.type_for_alias(kind)) for name, kind in COLUMNS.items()])


def sort_rows(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return sorted(rows, key=lambda r: (r["variant"], r["log"], r["sysid"]))


def write_rows(rows: Iterable[dict[str, Any]], path: str | Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(path)
    table = pa.Table.from_pylist(sort_rows(rows), schema=_schema())
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, out)
    return out


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a fleet output (ValueError naming the file if it is not one)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise ValueError(f"{path}: not a fleet output ({e})") from None
    missing = set(COLUMNS) - set(table.column_names)
    if missing:
        raise ValueError(f"{path}: not a fleet output (no column {', '.join(sorted(missing))})")
    return table.select(list(COLUMNS)).to_pylist()
