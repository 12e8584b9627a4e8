"""Write one benchmark's figures into its own section of docs/benchmarks.md."""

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
