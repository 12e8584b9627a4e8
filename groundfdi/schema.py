"""A small typed schema for TOML tables, with the documentation beside each field.

Parameter tables are dataclasses whose fields are declared with ``param()``:
the type hint is the expected type, the metadata carries the doc string, the
units and the source of the default. ``load_table`` validates a TOML table
against such a dataclass and builds it; every error names the file, the
dotted key and what was expected. ``reference_markdown`` renders the same
schema as documentation, so docs and validation cannot drift apart.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from pathlib import Path
from typing import Any


class ProfileError(ValueError):
    """A profile or config that does not match its schema."""

    def __init__(self, path: str | Path, key: str, expected: str, got: Any = dataclasses.MISSING):
        self.path = str(path)
        self.key = key
        self.expected = expected
        msg = f"{self.path}: {key or '<top level>'}: expected {expected}"
        if got is not dataclasses.MISSING:
            msg += f", got {_describe(got)}"
        super().__init__(msg)


def _describe(v: Any) -> str:
    r = repr(v)
    if len(r) > 60:
        r = r[:57] + "..."
    return f"{type(v).__name__} {r}"


def param(
    default: Any = dataclasses.MISSING,
    *,
    doc: str,
    units: str = "",
    source: str = "",
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple[Any, ...] | None = None,
) -> Any:
    """Declare a schema field. Mutable defaults (lists, dicts) are copied."""
    meta = {"doc": doc, "units": units, "source": source, "lo": lo, "hi": hi, "choices": choices}
    if isinstance(default, (list, dict)):
        snapshot = default
        return dataclasses.field(
            default_factory=lambda: _deepcopy(snapshot), metadata=meta
        )
    if dataclasses.is_dataclass(default):
        d = default
        return dataclasses.field(default_factory=lambda: dataclasses.replace(d), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _deepcopy(v: Any) -> Any:
    import copy

    return copy.deepcopy(v)


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is None:
        if dataclasses.is_dataclass(tp):
            return "table"
        return {float: "number", int: "integer", str: "string", bool: "boolean"}.get(
            tp, getattr(tp, "__name__", str(tp))
        )
    args = typing.get_args(tp)
    if origin is list:
        return f"array of {_type_name(args[0])}"
    if origin is dict:
        return f"table of {_type_name(args[1])}"
    if origin in (typing.Union, types.UnionType):
        names = [_type_name(a) for a in args if a is not type(None)]
        return " or ".join(names) + (" (optional)" if type(None) in args else "")
    if origin is typing.Literal:
        return " | ".join(repr(a) for a in args)
    return str(tp)


def _convert(tp: Any, value: Any, path: str | Path, key: str, meta: dict[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, path, key, meta)
            except ProfileError as e:
                errors.append(e)
        if len(errors) == 1:  # one type besides None (e.g. ServoMap | None): its precise error
            raise errors[0]
        raise ProfileError(path, key, _type_name(tp), value)
    if origin is typing.Literal:
        if value not in args:
            raise ProfileError(path, key, "one of " + ", ".join(repr(a) for a in args), value)
        return value
    if origin is list:
        if not isinstance(value, list):
            raise ProfileError(path, key, _type_name(tp), value)
        return [_convert(args[0], v, path, f"{key}[{i}]", {}) for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ProfileError(path, key, _type_name(tp), value)
        return {
            str(k): _convert(args[1], v, path, f"{key}.{k}", {}) for k, v in value.items()
        }
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ProfileError(path, key, "a table", value)
        return load_table(tp, value, path, key)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProfileError(path, key, "a number" + _units(meta), value)
        value = float(value)
        if not math.isfinite(value):
            raise ProfileError(path, key, "a finite number", value)
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProfileError(path, key, "an integer", value)
    elif tp is bool:
        if not isinstance(value, bool):
            raise ProfileError(path, key, "true or false", value)
    elif tp is str:
        if not isinstance(value, str):
            raise ProfileError(path, key, "a string", value)
    elif tp is Any:
        return value
    lo, hi, choices = meta.get("lo"), meta.get("hi"), meta.get("choices")
    if lo is not None and value < lo:
        raise ProfileError(path, key, f"a value >= {lo}", value)
    if hi is not None and value > hi:
        raise ProfileError(path, key, f"a value <= {hi}", value)
    if choices is not None and value not in choices:
        raise ProfileError(path, key, "one of " + ", ".join(map(repr, choices)), value)
    return value


def _units(meta: dict[str, Any]) -> str:
    u = meta.get("units")
    return f" [{u}]" if u else ""


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """``cls``'s resolved annotations (once per class: every replay loads its profiles)."""
    return typing.get_type_hints(cls)


def load_table(cls: type, table: dict[str, Any], path: str | Path, prefix: str = "") -> Any:
    """Validate ``table`` against dataclass ``cls`` and build it."""
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in table:
        if k not in fields:
            raise ProfileError(
                path, _join(prefix, k), "one of the known keys: " + ", ".join(sorted(fields))
            )
    kwargs = {}
    for name, f in fields.items():
        key = _join(prefix, name)
        if name in table:
            kwargs[name] = _convert(hints[name], table[name], path, key, dict(f.metadata))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ProfileError(path, key, f"a required {_type_name(hints[name])}{_units(f.metadata)}")
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if check is not None:
        try:
            check()
        except ProfileError:
            raise
        except ValueError as e:
            raise ProfileError(path, prefix, str(e)) from None
    return obj


def _join(prefix: str, k: str) -> str:
    return f"{prefix}.{k}" if prefix else k


def reference_markdown(cls: type, title: str, prefix: str = "") -> str:
    """Render the schema of ``cls`` (recursively) as a Markdown section."""
    out = [f"### `[{prefix}]` — {title}\n" if prefix else f"### {title}\n"]
    doc = (cls.__doc__ or "").strip()
    if doc:
        out.append(doc + "\n")
    out.append("| key | type | default | units | description (source) |")
    out.append("|---|---|---|---|---|")
    hints = _hints(cls)
    nested = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if f.default is not dataclasses.MISSING:
            default = repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            dv = f.default_factory()
            default = "(table)" if dataclasses.is_dataclass(dv) else repr(dv)
        else:
            default = "**required**"
        if len(default) > 40:
            default = default[:37] + "..."
        desc = f.metadata.get("doc", "")
        if f.metadata.get("source"):
            desc += f" ({f.metadata['source']})"
        out.append(
            f"| `{f.name}` | {_type_name(tp)} | `{default}` | {f.metadata.get('units', '')} "
            f"| {desc.replace('|', '/')} |"
        )
        if dataclasses.is_dataclass(tp):
            nested.append((tp, _join(prefix, f.name), f.metadata.get("doc", f.name)))
        elif typing.get_origin(tp) is dict and dataclasses.is_dataclass(typing.get_args(tp)[1]):
            nested.append((typing.get_args(tp)[1], _join(prefix, f.name) + ".NAME", f.metadata.get("doc", "")))
    out.append("")
    for tp, p, t in nested:
        out.append(reference_markdown(tp, t, p))
    return "\n".join(out)
