"""Airframe profiles and the monitor config (TOML, validated by ``schema``).

A profile is one TOML file per airframe::

    [airframe]     physical constants, envelope
    [telemetry]    which MAVLink message/field feeds each signal, units, PWM maps
    [pipelines]    run = [...]; one sub-table of parameters per pipeline

``load_profile(name_or_path)`` finds a profile by name in ``configs/`` of the
working directory, then in the packaged profiles (``packaged_configs()``), or by path.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ..schema import ProfileError, load_table, param
from ..telemetry.mapping import ServoMap, TelemetryMap

__all__ = [
    "ProfileError",
    "Profile",
    "AirframeParams",
    "TelemetryMap",
    "ServoMap",
    "MonitorConfig",
    "load_profile",
    "load_monitor_config",
    "find_config",
    "packaged_configs",
]

def packaged_configs() -> Path:
    """The profiles that ship with the package: ``groundfdi/configs/`` in an installed wheel or sdist
    (setup.py copies the repository's ``configs/`` there at build time), else the checkout's
    ``configs/`` beside the package (an editable install, or PYTHONPATH on a checkout)."""
    shipped = importlib.resources.files("groundfdi") / "configs"
    if isinstance(shipped, Path) and shipped.is_dir():
        return shipped
    return Path(__file__).resolve().parent.parent.parent / "configs"


PACKAGE_CONFIGS = packaged_configs()


def _config_dirs() -> list[Path]:
    dirs = [Path.cwd() / "configs", PACKAGE_CONFIGS]
    out: list[Path] = []
    for d in dirs:
        if d.is_dir() and d not in out:
            out.append(d)
    return out



@dataclass
class AirframeParams:
    """Physical constants and flight envelope of the airframe."""

    name: str = param(doc="airframe name (used in reports)")
    description: str = param("", doc="free text")
    mass: float = param(0.0, doc="take-off mass", units="kg", lo=0.0)
    wing_area: float = param(0.0, doc="reference wing area S", units="m^2", lo=0.0)
    wingspan: float = param(0.0, doc="wing span", units="m", lo=0.0)
    prop_diameter: float = param(0.0, doc="propeller diameter D", units="m", lo=0.0)
    propeller: Literal["fixed_pitch", "constant_speed"] = param(
        "fixed_pitch", doc="fixed_pitch, or constant_speed (a governor holds the shaft speed while the blade "
        "angle carries the power: thrust is then no function of shaft speed and airspeed, and the airspeed "
        "pipeline does not diagnose propulsion; `groundfdi calibrate` checks it against the logs)")
    stall_speed: float = param(0.0, doc="stall speed (envelope lower edge)", units="m/s", lo=0.0)
    cruise_speed: float = param(0.0, doc="nominal cruise airspeed", units="m/s", lo=0.0)
    max_speed: float = param(0.0, doc="never-exceed airspeed (envelope upper edge)", units="m/s", lo=0.0)
    flight_speed: float = param(
        0.0,
        doc="ground speed above which the aircraft counts as flying (0 = 0.8 x stall_speed)",
        units="m/s",
        lo=0.0,
    )

    @property
    def in_flight_speed(self) -> float:
        return self.flight_speed or 0.8 * self.stall_speed


@dataclass
class Profile:
    airframe: AirframeParams
    telemetry: TelemetryMap
    run: list[str]
    pipelines: dict[str, Any]
    path: str = ""
    rates: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)  # [rates.PIPELINE]

    @property
    def name(self) -> str:
        return self.airframe.name


def find_config(name_or_path: str | Path) -> Path:
    """Resolve a profile name (``banshee``) or a path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        if not p.is_file():
            raise ProfileError(p, "", "an existing profile file")
        return p
    for d in _config_dirs():
        c = d / f"{name_or_path}.toml"
        if c.is_file():
            return c
    known = sorted({c.stem for d in _config_dirs() for c in d.glob("*.toml")} - {"monitor"})
    raise ProfileError(name_or_path, "", f"a profile name (known: {', '.join(known)}) or a path")


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ProfileError(path, "", f"valid TOML ({e})") from None
    except UnicodeDecodeError as e:
        raise ProfileError(path, "", f"UTF-8 text (byte {e.start} is {e.object[e.start:e.start + 1]!r})") from None
    except OSError as e:
        raise ProfileError(path, "", f"a readable file ({e.strerror})") from None


def load_profile(name_or_path: str | Path) -> Profile:
    from ..pipeline import pipeline_class

    path = find_config(name_or_path)
    data = _read_toml(path)
    for k in data:
        if k not in ("airframe", "telemetry", "pipelines", "rates"):
            raise ProfileError(path, k, "one of the top-level tables airframe, telemetry, pipelines, rates")
    if "airframe" not in data:
        raise ProfileError(path, "airframe", "a required table [airframe]")
    airframe = load_table(AirframeParams, _table(data, "airframe", path), path, "airframe")
    telemetry = load_table(TelemetryMap, _table(data, "telemetry", path), path, "telemetry")
    from ..telemetry.decode import Decoder

    try:
        Decoder(telemetry)  # every listed source must be one the decoder knows, at load time
    except ValueError as e:
        key, _, what = str(e).partition(": ")
        raise ProfileError(path, key, f"a source the decoder knows ({what})") from None
    ptab = _table(data, "pipelines", path)
    run = ptab.get("run", ["health"])
    if not isinstance(run, list) or not all(isinstance(x, str) for x in run):
        raise ProfileError(path, "pipelines.run", "an array of pipeline names", run)
    if "health" not in run:
        run = ["health", *run]
    params: dict[str, Any] = {}
    for name in run:
        try:
            cls = pipeline_class(name)
        except KeyError as e:
            raise ProfileError(path, "pipelines.run", str(e.args[0])) from None
        table = ptab.get(name, {})
        if not isinstance(table, dict):
            raise ProfileError(path, f"pipelines.{name}", "a table", table)
        params[name] = (
            load_table(cls.params_type, table, path, f"pipelines.{name}") if cls.params_type else table
        )
    for k in ptab:
        if k != "run" and k not in run:
            raise ProfileError(path, f"pipelines.{k}", f"a pipeline listed in pipelines.run {run}")
    prof = Profile(airframe, telemetry, run, params, str(path), _rates(data, run, path))
    for name in run:
        hook = getattr(pipeline_class(name), "check_profile", None)
        if hook is not None:
            try:
                hook(params[name], prof)
            except ValueError as e:
                raise ProfileError(path, f"pipelines.{name}", str(e)) from None
    return prof


def _rates(data: dict[str, Any], run: list[str], path: Path) -> dict[str, dict[str, float]]:
    """``[rates.PIPELINE]``: signal = Hz, raising the input rates the pipeline needs."""
    from ..signals import SIGNALS

    out: dict[str, dict[str, float]] = {}
    for name, table in _table(data, "rates", path).items():
        if name not in run:
            raise ProfileError(path, f"rates.{name}", f"a pipeline listed in pipelines.run {run}")
        if not isinstance(table, dict):
            raise ProfileError(path, f"rates.{name}", "a table of signal = Hz", table)
        for sig, hz in table.items():
            if sig not in SIGNALS:
                raise ProfileError(path, f"rates.{name}.{sig}", f"a signal name ({', '.join(sorted(SIGNALS))})")
            if isinstance(hz, bool) or not isinstance(hz, (int, float)) or not 0 < hz <= 1000:
                raise ProfileError(path, f"rates.{name}.{sig}", "a rate in Hz, 0 < Hz <= 1000", hz)
        out[name] = {k: float(v) for k, v in table.items()}
    return out


def _table(data: dict[str, Any], key: str, path: Path) -> dict[str, Any]:
    v = data.get(key, {})
    if not isinstance(v, dict):
        raise ProfileError(path, key, "a table", v)
    return v


@dataclass
class AircraftEntry:
    """One known aircraft of the monitor config."""

    profile: str = param(doc="profile name in configs/ or path to a profile TOML")
    name: str = param("", doc="display name")
    mav_types: list[str] = param(
        [], doc="HEARTBEAT types (MAV_TYPE names, e.g. QUADROTOR) this entry also accepts besides fixed wing "
                "and VTOL; a system id whose HEARTBEAT says another type is not diagnosed")


@dataclass
class MonitorConfig:
    """The monitor config: which profile each system id flies, and the outputs."""

    default_profile: str = param(
        "banshee", doc="profile for a system id not listed under [aircraft], when adopt_unknown (a warning is shown)"
    )
    aircraft: dict[str, AircraftEntry] = param({}, doc="system id -> profile")
    adopt_unknown: bool | None = param(
        None, doc="diagnose a system id not under [aircraft] (with profile_by_type, else default_profile); "
                  "false: it is listed with a warning but never diagnosed nor the subject of a STATUSTEXT; "
                  "unset: true only when [aircraft] is empty")
    profile_by_type: dict[str, str] = param(
        {}, doc="HEARTBEAT type (MAV_TYPE name without the prefix: FIXED_WING, VTOL_TILTROTOR, QUADROTOR, ...) "
                "-> profile, for system ids not under [aircraft] (when adopt_unknown); fixed wing and VTOL "
                "not listed get default_profile, other types are not diagnosed")
    gcs_sysids: list[int] = param([255], doc="system ids that are ground stations, never aircraft")
    statustext_out: list[str] = param([], doc="MAVLink URLs STATUSTEXT alarms are sent to")
    source_system: int = param(254, doc="our own MAVLink system id", lo=1, hi=255)
    source_component: int = param(191, doc="our own MAVLink component id", lo=1, hi=255)
    alarm_log: str = param("groundfdi-alarms.jsonl", doc="append-only JSONL alarm log")
    link_lost_s: float = param(3.0, doc="silence after which an aircraft shows LINK LOST (> 0)", units="s")
    request_rates: bool = param(
        False, doc="ask each aircraft for the message rates its pipelines need (MAV_CMD_SET_MESSAGE_INTERVAL, "
                   "else REQUEST_DATA_STREAM) and say when they do not arrive; `monitor --request-rates`")
    latch_critical: bool = param(
        True, doc="a critical alarm stays raised until its condition has cleared and the operator has "
                  "acknowledged it (false: it clears with its condition, as in replay)")
    workers: int = param(
        0, doc="worker processes the aircraft are sharded over (system id % workers; `monitor --workers N`); "
               "0: the pipelines run in the monitor's own process", lo=0, hi=64)
    operator: str = param("", doc="who acknowledges, in the alarm log (empty: the login name)")
    signing_key_file: str = param("", doc="file with the MAVLink 2 signing passphrase (empty: off)")
    require_signing: bool = param(False, doc="drop unsigned / wrongly signed packets")
    path: str = param("", doc="(set by the loader)")

    def validate(self) -> None:
        from ..telemetry.vehicle import MAV_TYPE_BY_NAME

        for k in self.aircraft:
            if not k.isdigit() or not 1 <= int(k) <= 255:
                raise ValueError(f"[aircraft] keys to be system ids 1-255, got {k!r}")
        if not self.link_lost_s > 0:
            raise ValueError(f"link_lost_s to be > 0 s, got {self.link_lost_s!r}")
        for sysid in self.gcs_sysids:
            if not 1 <= sysid <= 255:
                raise ValueError(f"gcs_sysids to be system ids 1-255, got {sysid!r}")
        names = [*self.profile_by_type] + [t for e in self.aircraft.values() for t in e.mav_types]
        for name in names:
            if name not in MAV_TYPE_BY_NAME:
                raise ValueError(f"MAV_TYPE names (FIXED_WING, QUADROTOR, ...), got {name!r}")

    def adopts(self, sysid: int) -> bool:
        """Whether ``sysid`` may be diagnosed at all: named under [aircraft], or ``adopt_unknown``
        (unset: only when [aircraft] is empty)."""
        if str(sysid) in self.aircraft:
            return True
        return not self.aircraft if self.adopt_unknown is None else self.adopt_unknown

    def profile_for(self, sysid: int, mav_type: str | None = None) -> tuple[str | None, bool]:
        """(profile name or None = not diagnosed, whether the config chose it) for a system id
        whose HEARTBEAT says ``mav_type`` (a MAV_TYPE name; None: no HEARTBEAT heard)."""
        from ..telemetry.vehicle import FIXED_WING_TYPES, GENERIC

        winged = mav_type is None or mav_type == GENERIC or mav_type in FIXED_WING_TYPES
        e = self.aircraft.get(str(sysid))
        if e and (winged or mav_type in e.mav_types):
            return e.profile, True
        if mav_type in self.profile_by_type:
            return self.profile_by_type[mav_type], True
        return (self.default_profile, False) if winged else (None, False)


def default_monitor_config_path() -> Path | None:
    """``configs/monitor.toml`` of the working directory or the one shipped with the package."""
    for d in _config_dirs():
        if (d / "monitor.toml").is_file():
            return d / "monitor.toml"
    return None


def load_monitor_config(path: str | Path | None) -> MonitorConfig:
    """Load a monitor config; ``None`` = the default ``configs/monitor.toml`` (or built-in defaults)."""
    if path is None:
        path = default_monitor_config_path()
        if path is None:
            return MonitorConfig()
    p = Path(path)
    data = _read_toml(p)
    cfg = load_table(MonitorConfig, data, p)
    # every profile named must exist and load, and the error names the config key
    for key, profile in [("default_profile", cfg.default_profile)] + [
        (f"aircraft.{k}.profile", e.profile) for k, e in cfg.aircraft.items()
    ] + [(f"profile_by_type.{k}", v) for k, v in cfg.profile_by_type.items()]:
        try:
            load_profile(_relative_to(profile, p))
        except ProfileError as e:
            raise ProfileError(p, key, f"a loadable profile ({e})", profile) from None
    return dataclasses.replace(cfg, path=str(p))


def _relative_to(profile: str, config: Path) -> str:
    """A profile path in a config is relative to the config's folder; a bare name is looked up."""
    if profile.endswith(".toml") and not Path(profile).is_absolute():
        cand = config.parent / profile
        if cand.is_file():
            return str(cand)
    return profile
