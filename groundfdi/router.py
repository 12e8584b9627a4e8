"""The ``Router``: one ``Aircraft`` per MAVLink system id, and what a system is.

What a system is comes from its HEARTBEAT (``telemetry.vehicle``); see ``Router``.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from typing import Any

from .aircraft import Aircraft
from .events import Event
from .profile import MonitorConfig, Profile, load_profile
from .telemetry import vehicle

#: message types that make a system id an aircraft
CONTRACT_MESSAGES = frozenset({
    "ATTITUDE", "VFR_HUD", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "HIGHRES_IMU", "SCALED_IMU",
    "SCALED_IMU2", "SCALED_IMU3", "RAW_IMU", "RPM", "EFI_STATUS", "ESC_TELEMETRY_1_TO_4", "AOA_SSA",
    "SERVO_OUTPUT_RAW", "NAV_CONTROLLER_OUTPUT", "SCALED_PRESSURE", "AIRSPEED", "WIND", "SCALED_PRESSURE2",
    "SCALED_PRESSURE3", "ESC_TELEMETRY_5_TO_8", "RAW_RPM",
})
#: how long contract messages of a new system wait for its HEARTBEAT (ArduPilot and PX4 send 1 Hz)
HEARTBEAT_WAIT_S = 3.0


class Router:
    """Routes messages by system id to one ``Aircraft`` each.

    What a system is comes from its HEARTBEAT (``telemetry.vehicle``): ground stations (listed,
    or MAV_TYPE_GCS) and components without an autopilot are never aircraft; fixed wing and VTOL
    get a profile (``MonitorConfig.profile_for``: the [aircraft] entry, ``profile_by_type``, else
    the default profile with a warning). A system id the config does not name under [aircraft]
    is a stranger: when the config names aircraft it is listed in ``not_diagnosed`` with one
    warning and never diagnosed (so never the subject of a STATUSTEXT), unless ``adopt_unknown``
    (``MonitorConfig.adopts``). Other types (multirotors, rovers, ...) are not diagnosed
    unless the config names them, and one line says so. Contract messages before a system's
    first HEARTBEAT wait for it (counted as ``awaiting_heartbeat``) for up to
    ``HEARTBEAT_WAIT_S``; a system that sends none by then is taken as of unknown type.
    ``airframe`` (replay ``--airframe``) forces one profile on every system, whatever its type.
    """

    def __init__(self, config: MonitorConfig | None = None, airframe: str | None = None,
                 record_series: bool = False,
                 on_new: Callable[[Aircraft], None] | None = None,
                 overrides: dict[str, Any] | None = None) -> None:
        self.config = config or MonitorConfig()
        self.airframe = airframe
        self.record_series = record_series
        self.aircraft: dict[int, Aircraft] = {}
        self.gcs: set[int] = set(self.config.gcs_sysids)
        self.not_diagnosed: dict[int, str] = {}  # sysid -> its MAV_TYPE name
        self.ignored: dict[str, int] = defaultdict(int)
        self.warnings: list[str] = []
        self.on_new = on_new
        self._profiles: dict[str, Profile] = {}
        self.overrides = overrides or {}  # dotted profile keys set on every profile (profile.edit.load_variant)
        self._waiting: dict[int, float] = {}  # sysid -> receive time of its first message

    def _profile(self, name: str) -> Profile:
        p = self._profiles.get(name)
        if p is None:
            if self.overrides:
                from .profile.edit import load_variant

                p = self._profiles[name] = load_variant(name, self.overrides)
            else:
                p = self._profiles[name] = load_profile(name)
        return p

    def route(self, msg: Any, recv_t: float, t_rel: float) -> list[Event]:
        sysid = msg.get_srcSystem()
        ac = self.aircraft.get(sysid)
        if ac is not None:
            return ac.handle(msg, recv_t, t_rel)
        mtype = msg.get_type()
        if sysid in self.gcs or sysid == 0:
            self.ignored["gcs"] += 1
            return []
        if sysid in self.not_diagnosed:
            self.ignored["not_diagnosed"] += 1
            return []
        if mtype == "HEARTBEAT":
            if msg.type == vehicle.GCS:
                self.gcs.add(sysid)
                self.ignored["gcs"] += 1
                return []
            if msg.autopilot == vehicle.AUTOPILOT_INVALID:
                self.ignored["not_aircraft"] += 1
                return []
            ac = self._new_aircraft(sysid, vehicle.type_name(msg.type))
            return ac.handle(msg, recv_t, t_rel) if ac else []
        if mtype not in CONTRACT_MESSAGES:
            self.ignored["not_aircraft"] += 1
            return []
        if self.airframe is None:
            first = self._waiting.setdefault(sysid, recv_t)
            if 0.0 <= recv_t - first < HEARTBEAT_WAIT_S:
                self.ignored["awaiting_heartbeat"] += 1
                return []
        ac = self._new_aircraft(sysid, None)
        return ac.handle(msg, recv_t, t_rel) if ac else []

    def aircraft_for(self, sysid: int, mav_type: str | None, unknown_why: str) -> Aircraft | None:
        """The aircraft of a source that says what it is itself (an onboard log: its parameters and
        banner, not a HEARTBEAT), or None when it is not diagnosed (the warning says why);
        ``unknown_why`` replaces "sent no HEARTBEAT" when ``mav_type`` is None."""
        return self.aircraft.get(sysid) or self._new_aircraft(sysid, mav_type, unknown_why)

    def _new_aircraft(self, sysid: int, mav_type: str | None,
                      unknown_why: str = "sent no HEARTBEAT") -> Aircraft | None:
        self._waiting.pop(sysid, None)
        if self.airframe is not None:
            name: str | None = self.airframe
            configured = True
        else:
            name, configured = self.config.profile_for(sysid, mav_type)
            if name is None:
                self.not_diagnosed[sysid] = mav_type or ""
                self.warnings.append(f"sys{sysid} is {vehicle.describe(mav_type or 'unknown')}: not diagnosed")
                return None
            if not self.config.adopts(sysid):
                self.not_diagnosed[sysid] = mav_type or ""
                self.warnings.append(f"sys{sysid} is not in the monitor config's [aircraft]: not diagnosed "
                                     "(adopt_unknown = true diagnoses it)")
                return None
            if not configured:
                why = unknown_why if mav_type is None else "is not in the monitor config"
                self.warnings.append(f"sys{sysid} {why}; using the default profile {name!r}")
        ac = Aircraft(sysid, self._profile(name), self.record_series, configured)
        ac.mav_type = mav_type
        self.aircraft[sysid] = ac
        if self.on_new:
            self.on_new(ac)
        return ac
