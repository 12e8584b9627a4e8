"""Write one benchmark's figures into its own section of docs/benchmarks.md, or between a script's
markers in another doc."""

from __future__ import annotations

import datetime
import re
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
HEAD = """# Benchmarks

Each section is written by its script (`--update-docs`); every figure is a
ratio against a baseline measured in the same run, on this project's 2-core
machine. Re-run a script to refresh its section.
"""


def update_section(title: str, body: str, command: str) -> None:
    text = DOC.read_text() if DOC.exists() else HEAD
    stamp = datetime.date.today().isoformat()
    block = f"## {title}\n\n`{command}` ({stamp})\n\n{body.strip()}\n"
    pat = re.compile(rf"^## {re.escape(title)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pat.search(text):
        text = pat.sub(lambda _: block + "\n", text)
    else:
        text = text.rstrip() + "\n\n" + block
    DOC.write_text(text.rstrip() + "\n")


def write_between_markers(doc: Path, name: str, tables_md: str, reports: dict[str, str], new_doc_head: str) -> None:
    """Put ``tables_md`` and each calibration report (folded) between ``<!-- NAME:begin -->`` and
    ``<!-- NAME:end -->`` of ``doc`` (created with ``new_doc_head`` if missing; the markers appended
    if absent), keeping the rest of the file."""
    b, e = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = doc.read_text() if doc.exists() else new_doc_head
    if b not in text:
        text += f"\n{b}\n{e}\n"
    cal = "\n\n".join(f"<details><summary>calibration report, {af}</summary>\n\n```\n{r.strip()}\n```\n\n</details>"
                      for af, r in reports.items())
    head, _, rest = text.partition(b)
    _, _, tail = rest.partition(e)
    doc.write_text(f"{head}{b}\n{tables_md}\n\n{cal}\n{e}{tail}")
