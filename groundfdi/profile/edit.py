"""Write values into a profile TOML keeping its comments and layout.

``set_values(src, dst, {"pipelines.airspeed.gamma_r1": 12.3}, note)`` copies
``src`` to ``dst`` replacing each key's value in place (``key = value  # note``)
or adding it to its table (creating the table at the end if needed). Values
are numbers, booleans, strings or flat lists of them. The result is parsed
back with ``tomllib`` to make sure it is valid.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(float(f"{v:.6g}"))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if hasattr(v, "item"):
        return toml_value(v.item())
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


_HEADER = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")


def set_values(src: str | Path, dst: str | Path, values: dict[str, Any], note: str = "") -> Path:
    lines = Path(src).read_text().splitlines()
    comment = f"  # {note}" if note else ""
    for dotted, v in values.items():
        table, _, key = dotted.rpartition(".")
        lines = _set_one(lines, table, key, toml_value(v) + comment)
    text = "\n".join(lines) + "\n"
    tomllib.loads(text)  # must still parse
    out = Path(dst)
    out.write_text(text)
    return out


def _set_one(lines: list[str], table: str, key: str, rendered: str) -> list[str]:
    cur = ""
    start = end = None
    key_re = re.compile(rf"^\s*{re.escape(key)}\s*=")
    for i, line in enumerate(lines):
        m = _HEADER.match(line)
        if m:
            if cur == table and start is not None and end is None:
                end = i
            cur = m.group(1).strip()
            if cur == table:
                start = i
            continue
        if cur == table and key_re.match(line):
            lines[i] = f"{key} = {rendered}"
            return lines
    if start is None:
        return [*lines, "", f"[{table}]", f"{key} = {rendered}"]
    if end is None:
        end = len(lines)
    while end > start + 1 and not lines[end - 1].strip():
        end -= 1
    return [*lines[:end], f"{key} = {rendered}", *lines[end:]]


def load_variant(name_or_path: str | Path, values: dict[str, Any]) -> Any:
    """The profile ``name_or_path`` with ``values`` (dotted keys -> values) set, loaded and
    validated as a file would be (``set_values`` into a scratch copy); a ``pipelines.NAME.*``
    key of a pipeline the profile does not run is left out (a sweep of one pipeline's
    parameter leaves the other airframes as they are). The result keeps the original path."""
    import dataclasses
    import tempfile

    from . import find_config, load_profile

    base = load_profile(name_or_path)
    own = {k: v for k, v in values.items()
           if not (k.startswith("pipelines.") and k.split(".")[1] not in base.run)}
    if not own:
        return base
    src = find_config(name_or_path)
    with tempfile.TemporaryDirectory() as d:
        prof = load_profile(set_values(src, Path(d) / src.name, own, note="variant"))
    return dataclasses.replace(prof, path=base.path)
