"""``groundfdi fleet sweep``: a grid of profile variants over a corpus, and its operating curve.

``--set pipelines.airspeed.level_k=1.4,1.6,1.8`` (repeatable) gives the values of one key; the
grid is every combination. Each variant runs ``fleet check`` with those keys set on every
profile that runs the pipeline (``profile.edit.load_variant``: validated as a file would be),
and is scored on the logs with a truth file: detection rate (truth faults detected / all),
detection delays, false alarms per flight hour. The plot puts each variant at (median delay,
false alarms per hour): the curve a threshold is picked from.
"""

from __future__ import annotations

import itertools
import json
import math
import statistics
import tomllib
from pathlib import Path
from typing import Any

from rich.table import Table

from ..profile import MonitorConfig, ProfileError


def parse_sets(sets: list[str]) -> dict[str, list[Any]]:
    """``KEY=V1,V2,...`` strings -> key -> values (TOML scalars: 1.4, 3, true, "x")."""
    out: dict[str, list[Any]] = {}
    for s in sets:
        key, eq, vals = s.partition("=")
        key = key.strip()
        if not eq or not key or not vals.strip() or key.count(".") < 1:
            raise ValueError(f"--set {s!r}: expected TABLE.KEY=V1,V2,... (e.g. pipelines.airspeed.level_k=1.4,1.6)")
        values = []
        for v in vals.split(","):
            try:
                values.append(tomllib.loads(f"v = {v.strip()}")["v"])
            except tomllib.TOMLDecodeError:
                raise ValueError(f"--set {key}: {v.strip()!r} is not a TOML value (a number, true/false, "
                                 '"text")') from None
        if key in out:
            raise ValueError(f"--set {key} given twice")
        out[key] = values
    return out


def variant_name(values: dict[str, Any]) -> str:
    """``airspeed.level_k=1.4 health.frozen_after_s=2.0``: the values as they would be written."""
    from ..profile.edit import toml_value

    return " ".join(f"{k.removeprefix('pipelines.')}={toml_value(v)}" for k, v in values.items())


def grid(sets: dict[str, list[Any]]) -> dict[str, dict[str, Any]]:
    """Every combination of the values: variant name -> overrides."""
    keys = list(sets)
    combos = (dict(zip(keys, vals, strict=True)) for vals in itertools.product(*sets.values()))
    return {variant_name(c): c for c in combos}


def profiles_in_use(airframe: str | None, cfg: MonitorConfig) -> list[str]:
    """The profiles a run may give an aircraft: ``--airframe``, else those the config names."""
    from ..profile import _relative_to

    if airframe:
        return [airframe]
    names = [cfg.default_profile, *(e.profile for e in cfg.aircraft.values()), *cfg.profile_by_type.values()]
    if cfg.path:
        names = [_relative_to(n, Path(cfg.path)) for n in names]
    return list(dict.fromkeys(names))


def validate(variants: dict[str, dict[str, Any]], profiles: list[str]) -> None:
    """Every variant must load on every profile in use (ProfileError naming the key), and each
    key's pipeline must run in at least one of them."""
    from ..profile import load_profile
    from ..profile.edit import load_variant

    runs = {p: load_profile(p).run for p in profiles}
    for values in variants.values():
        for key in values:
            parts = key.split(".")
            if parts[0] == "pipelines" and not any(parts[1] in r for r in runs.values()):
                raise ValueError(f"--set {key}: no profile in use runs pipeline {parts[1]!r} "
                                 f"(profiles: {', '.join(sorted({Path(p).stem for p in profiles}))})")
        for p in profiles:
            try:
                load_variant(p, values)
            except ProfileError as e:
                raise ProfileError(p, "", f"a profile with {variant_name(values)} ({e})") from None


def score(rows: list[dict[str, Any]], variants: list[str]) -> list[dict[str, Any]]:
    """Per variant, over the logs with a truth file: detection rate, delays, false alarms per hour."""
    out = []
    for name in variants:
        rs = [r for r in rows if r["variant"] == name and r["has_truth"]]
        faults = sum(r["truth_faults"] for r in rs)
        delays = [d for r in rs for d in json.loads(r["delays_s"])]
        hours = sum({r["log"]: r["duration_s"] for r in rs}.values()) / 3600.0
        false = sum(r["false_alarms"] for r in rs)
        out.append({
            "variant": name, "logs": len({r["log"] for r in rs}), "hours": hours, "faults": faults,
            "detected": sum(r["detected"] for r in rs),
            "detection_rate": sum(r["detected"] for r in rs) / faults if faults else math.nan,
            "delay_median_s": statistics.median(delays) if delays else math.nan,
            "delay_max_s": max(delays) if delays else math.nan,
            "false_alarms": false, "false_per_hour": false / hours if hours > 0 else math.nan,
            "errors": len({r["log"] for r in rs if r["error"]}),
        })
    return out


def score_table(scores: list[dict[str, Any]]) -> Table:
    t = Table(title="groundfdi fleet sweep")
    for col in ("variant", "logs", "hours", "detected", "rate", "delay s median", "delay s max", "false alarms",
                "false /h", "errors"):
        t.add_column(col, justify="left" if col == "variant" else "right")
    for s in scores:
        t.add_row(s["variant"], str(s["logs"]), f"{s['hours']:.2f}", f"{s['detected']}/{s['faults']}",
                  f"{s['detection_rate']:.2f}", f"{s['delay_median_s']:.1f}", f"{s['delay_max_s']:.1f}",
                  str(s["false_alarms"]), f"{s['false_per_hour']:.2f}", str(s["errors"]))
    return t


def plot_curve(scores: list[dict[str, Any]], path: str | Path) -> Path:
    """False alarms per flight hour against the median detection delay, one labelled point per
    variant (needs matplotlib, the ``plot`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..calibrate import RULE_OF_THREE

    fig, ax = plt.subplots(figsize=(7, 5))
    xs = [s["delay_median_s"] for s in scores]
    ys = [s["false_per_hour"] for s in scores]
    ax.plot(xs, ys, "o-", color="tab:blue")
    for i, (s, x, y) in enumerate(zip(scores, xs, ys, strict=True)):
        label = " ".join(k.rsplit(".", 1)[-1] + "=" + v for k, v in (part.split("=", 1)  # level_k=1.4
                                                                      for part in s["variant"].split(" ")))
        ax.annotate(f"{label}\n{s['detected']}/{s['faults']} detected", (x, y), textcoords="offset points",
                    xytext=(6, 8) if i % 2 == 0 else (6, -26), fontsize=8)
    hours = max((s["hours"] for s in scores), default=0.0)
    if hours > 0:  # no false alarm in H hours shows the rate below 3 / H per hour (95 %), not zero
        ax.axhline(RULE_OF_THREE / hours, ls="--", lw=0.8, color="grey")
        ax.annotate(f"0 in {hours:.2f} h: rate < {RULE_OF_THREE / hours:.2f}/h (95 %)", (0.99, RULE_OF_THREE / hours),
                    xycoords=("axes fraction", "data"), textcoords="offset points", xytext=(0, 3), fontsize=7,
                    color="grey", ha="right")
    ax.set_xlabel("median detection delay [s]")
    ax.set_ylabel("false alarms per flight hour [1/h]")
    keys = sorted({part.split("=")[0] for sc in scores for part in sc["variant"].split(" ")})
    ax.set_title(f"operating curve of {', '.join(keys)}: {len(scores)} variants over "
                 f"{scores[0]['logs'] if scores else 0} logs, {hours:.2f} flight h", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.margins(0.25)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
