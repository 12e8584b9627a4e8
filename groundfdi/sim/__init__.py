"""Seeded simulators that write the telemetry contract's messages and a truth file.

Each simulator module registers its scenarios with ``@scenario``. A scenario
function gets a ``MavEmitter`` factory (one emitter per sysid) and a seed and
calls the emitters with record times ``T0_UNIX + t``; it returns the truth
faults. The caller decides where the bytes go: a ``.tlog`` file (``simulate``)
or a real-time UDP stream (the demo), so the same code serves both.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..telemetry.encode import MavEmitter, TlogWriter

#: fixed epoch of every simulated log (2027-01-15T08:00:00Z), for bit-for-bit logs
T0_UNIX = 1_800_000_000.0


@dataclass
class TruthFault:
    """One injected fault (DESIGN.md ground-truth format; times since first record)."""

    sysid: int
    pipeline: str
    fault: str
    kind: str
    t_start: float
    t_end: float | None
    magnitude: float
    units: str
    sensor: str = ""
    detect_within_s: float | None = None
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if not d["params"]:
            del d["params"]
        if d["detect_within_s"] is None:
            del d["detect_within_s"]
        return d


EmitterFactory = Callable[[int], MavEmitter]
ScenarioFn = Callable[[EmitterFactory, int], list[TruthFault]]


@dataclass
class Scenario:
    name: str
    doc: str
    fn: ScenarioFn
    seed: int = 1
    #: an autopilot style over the simulator's frames (``sim.autopilot_style.Style``), or None
    style: Any = None
    #: more keys of its truth file (``events``: expected counts of info events, groundfdi.check)
    truth_extra: dict[str, Any] = field(default_factory=dict)


SCENARIOS: dict[str, Scenario] = {}


def scenario(name: str, doc: str, seed: int = 1) -> Callable[[ScenarioFn], ScenarioFn]:
    def deco(fn: ScenarioFn) -> ScenarioFn:
        SCENARIOS[name] = Scenario(name, doc, fn, seed)
        return fn

    return deco


def load_scenarios() -> dict[str, Scenario]:
    import importlib
    import pkgutil

    for mod in pkgutil.iter_modules(__path__):
        if not mod.name.startswith("_"):
            importlib.import_module(f"{__name__}.{mod.name}")
    return SCENARIOS


#: log suffixes that share one truth file (``NAME.truth.json`` for NAME.tlog, NAME.bin, NAME.ulg)
LOG_SUFFIXES = (".tlog", ".bin", ".ulg")
#: onboard formats ``simulate`` writes, by suffix (``sim.onboard_logs``)
ONBOARD_SUFFIXES = {".bin": "dataflash", ".ulg": "ulog"}


def truth_path(log: str | Path) -> Path:
    p = Path(log)
    stem = p.name
    for suf in LOG_SUFFIXES:
        if stem.lower().endswith(suf):
            stem = stem[: -len(suf)]
            break
    return p.with_name(stem + ".truth.json")


def write_truth(path: str | Path, faults: list[TruthFault], extra: dict[str, Any] | None = None) -> None:
    doc: dict[str, Any] = {"faults": [f.to_dict() for f in faults]}
    if extra:
        doc.update(extra)
    Path(path).write_text(json.dumps(doc, indent=2) + "\n")


def simulate(name: str, out: str | Path, seed: int | None = None,
             autopilot: str | None = None) -> tuple[Path, Path]:
    """Run scenario ``name`` into the tlog ``out`` and write its truth file beside it;
    ``autopilot`` ('ardupilot', 'px4') gives its frames that autopilot's style
    (``sim.autopilot_style``) on top of the scenario's own."""
    scen = load_scenarios().get(name)
    if scen is None:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(sorted(SCENARIOS))}")
    buf = io.BytesIO()
    writer: Callable[[float, bytes], None] = TlogWriter(buf)
    st = scen.style
    if autopilot is not None:  # replaces the scenario's own style
        from .autopilot_style import style

        st = style(autopilot)
    extra: dict[str, Any] = dict(scen.truth_extra)
    if st is not None:
        from .autopilot_style import StyledSink

        writer = StyledSink(writer, st)
        extra["autopilot"] = st.name
    emitters: dict[int, MavEmitter] = {}

    def factory(sysid: int) -> MavEmitter:
        if sysid not in emitters:
            emitters[sysid] = MavEmitter(writer, sysid=sysid, compid=1)
        return emitters[sysid]

    faults = scen.fn(factory, scen.seed if seed is None else seed)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    onboard = ONBOARD_SUFFIXES.get(out.suffix.lower())
    if onboard is None:
        out.write_bytes(buf.getvalue())
    else:  # the same flight as the autopilot would log it
        _write_onboard(buf.getvalue(), out, onboard, sorted(emitters)[0] if emitters else 1,
                       [f.to_dict() for f in faults])
    tp = truth_path(out)
    write_truth(tp, faults, {"scenario": name, "seed": scen.seed if seed is None else seed,
                             **extra})
    return out, tp


def _write_onboard(tlog: bytes, out: Path, kind: str, sysid: int, faults: list[dict[str, Any]]) -> None:
    """The flight as its autopilot would log it, until past its last fault (``onboard_span``)."""
    import tempfile

    from ..profile import load_monitor_config, load_profile
    from .onboard_logs import onboard_span, tlog_to_onboard

    name, _ = load_monitor_config(None).profile_for(sysid, "FIXED_WING")
    kind_of_airspeed = load_profile(name).telemetry.airspeed_kind if name else "IAS"
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d) / "flight.tlog"
        tmp.write_bytes(tlog)
        tlog_to_onboard(tmp, out, kind, sysid, kind_of_airspeed, until_s=onboard_span(faults))
