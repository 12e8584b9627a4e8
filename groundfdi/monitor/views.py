"""What the dashboard shows of one aircraft (``AircraftView``) and the number formats it uses."""

from __future__ import annotations

import math
import time
from typing import Any

from rich.text import Text

STYLE_ALARM = "bold white on red"
STYLE_LOST = "bold white on red"


# ---------------------------------------------------------------------- formatting
def fmt(v: Any, fmt: str = ".1f") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt)


def fmt_stat(v: float) -> str:
    """Compact number for statistics: 0.106 -> 0.11, 159.12 -> 159, 1.2e-5 -> 1.2e-05."""
    if not math.isfinite(v):
        return "-"
    a = abs(v)
    if a == 0:
        return "0"
    if a >= 100:
        return f"{v:.0f}"
    if a >= 1:
        return f"{v:.1f}"
    if a >= 0.01:
        return f"{v:.2f}"
    return f"{v:.1e}"


def fmt_clock(unix: float) -> str:
    return time.strftime("%H:%M:%S", time.localtime(unix)) if math.isfinite(unix) else "--:--:--"


def fmt_estimate(est: dict[str, Any]) -> str:
    parts = []
    for k, v in est.items():
        if isinstance(v, float):
            parts.append(f"{k}={fmt_stat(v)}")
        elif isinstance(v, (list, tuple)):
            parts.append(f"{k}={'+'.join(str(x) for x in v)}")
        else:
            parts.append(f"{k}={v}")
    return " ".join(parts)


def stat_label(name: str) -> str:
    return name.removeprefix("glrt_").upper() if name.startswith("glrt_") else name


# ---------------------------------------------------------------------- per-aircraft view
class AircraftView:
    """What the dashboard shows of one aircraft, read from its state at render time."""

    def __init__(self, mon: Any, ac: Any, now: float) -> None:
        self.ac = ac
        self.sysid = ac.sysid
        entry = mon.config.aircraft.get(str(ac.sysid))
        self.name = entry.name if entry and entry.name else ""
        self.airframe = ac.profile.name + ("" if ac.profile_configured else " (default)")
        heard = ac.link.last_heard
        self.silent = now - heard if heard == heard else math.inf
        self.lost = ac.sysid in mon.lost or self.silent > mon.config.link_lost_s
        self.rate = sum(ac.link.rates().values()) if not self.lost else 0.0
        self.alarms = mon.board.active_for(ac.sysid)
        rates = getattr(mon, "rates", None)  # (sharded: the worker's, in the snapshot)
        self.request = rates.status(ac.sysid) if rates is not None else getattr(ac, "request", "")
        sig = ac.sig
        self.v = sig.value
        self.t = ac.t

    def link_text(self) -> Text:
        if self.lost:
            s = "LINK LOST" + (f" {self.silent:.0f}s" if math.isfinite(self.silent) else "")
            return Text(s, style=STYLE_LOST)
        return Text(f"OK {self.rate:.0f} msg/s", style="green")

    def status_text(self) -> Text:
        if self.lost:
            return Text("no data: no diagnosis", style="yellow")
        if any(not a.acknowledged for a in self.alarms):
            return Text("ALARM", style=STYLE_ALARM + " blink")
        if self.alarms:
            return Text("ALARM (ack)", style="bold red")
        stale = [p.name for p in self.ac.pipelines if p.stale]
        if stale:
            return Text(f"stale: {','.join(stale)}", style="yellow")
        off = self.ac.diagnosis_off()
        if off:
            return Text(f"diagnosis off: {','.join(off)}", style="yellow")
        return Text("normal", style="green")

    def signals(self) -> list[tuple[str, str]]:
        """(label, value) of the key signals: measured airspeed beside the estimates."""
        v = self.v
        out = [("airspeed", fmt(v.get("airspeed")) + " m/s")]
        for p in self.ac.pipelines:  # each pipeline's own estimates (Pipeline.display)
            out.extend((label, f"{fmt(x)} {unit}") for label, x, unit in p.display(self.ac.sig))
        if "wind_speed" in v and not any(k == "wind est" for k, _ in out):
            d = v.get("wind_dir_to", math.nan)
            out.append(("wind (AP)", f"{v['wind_speed']:.1f} m/s from {math.degrees(d + math.pi) % 360:03.0f}"))
        if "groundspeed" in v:
            out.append(("groundspd", fmt(v["groundspeed"]) + " m/s"))
        if "alt" in v:
            out.append(("alt", fmt(v["alt"], ".0f") + " m"))
        return out

    def tests(self) -> list[tuple[str, list[Text]]]:
        """Per pipeline: its statistics against their thresholds and its estimator state."""
        rows = []
        for p in self.ac.pipelines:
            gate = self.ac.gates[p.name]
            if gate.state != "on":  # (rate_gate: not run on inputs below the rates it needs)
                why = f"off: {gate.reason}" if gate.state == "off" else "measuring input rates"
                rows.append((p.name, [Text(why, style="yellow")]))
                continue
            s = p.series
            parts: list[Text] = []
            for stat, thr in getattr(p, "thresholds", {}).items():
                x, g = s.get(stat, math.nan), s.get(thr, math.nan)
                over = math.isfinite(x) and math.isfinite(g) and x > g
                parts.append(Text(f"{stat_label(stat)} {fmt_stat(x)}/{fmt_stat(g)}",
                                  style="bold red" if over else ""))
            state = p.state_text()
            if state:
                parts.append(Text(state, style="yellow" if state.startswith("FROZEN") else "cyan"))
            if p.stale:
                parts.append(Text(f"stale ({p.stale_reason})" if p.stale_reason else "stale", style="yellow"))
            if not parts:
                parts.append(Text("ok", style="green"))
            rows.append((p.name, parts))
        return rows

    def rates(self) -> str:
        r = self.ac.link.rates()
        top = sorted(r.items(), key=lambda kv: -kv[1])
        return " ".join(f"{k} {v:.0f}" for k, v in top)
