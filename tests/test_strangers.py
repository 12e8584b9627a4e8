"""Who is an aircraft on the live monitor: a system id the monitor config does not name is
listed but never diagnosed, and never the subject of a STATUSTEXT, unless ``adopt_unknown``."""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path

import pytest
from flightgen import Flight, write_flight
from test_monitor import drain, frozen_raised, health_only_config, records, statustexts, with_monitor

from groundfdi.monitor.daemon import Monitor
from groundfdi.monitor.demo import UdpStreamer
from groundfdi.profile import AircraftEntry, MonitorConfig
from groundfdi.sinks import read_jsonl


@pytest.fixture(scope="module")
def two_frozen(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """sys1 (named in the config) and sys42 (a stranger), both with a valid-CRC stream whose
    pitot freezes at 4 s: diagnosed, either would raise the critical airspeed alarm."""
    return write_flight(tmp_path_factory.mktemp("strangers") / "two.tlog",
                        Flight(duration=14.0, freeze_airspeed_at=4.0, sysids=(1, 42), gcs_statustext=False))


def run_live(cfg: MonitorConfig, log: Path, recs: list[tuple[float, bytes]],
             workers: int = 0) -> tuple[Monitor, list[tuple]]:
    """Stream ``recs`` into a Monitor on loopback (``workers``: sharded); (the monitor, every
    STATUSTEXT it sent to the ground station and back on the aircraft's link)."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.05)
    mon = Monitor(cfg, ["udpin:127.0.0.1:0"], [f"udpout:127.0.0.1:{gcs.getsockname()[1]}"], log, workers=workers)
    sim: dict[str, UdpStreamer] = {}

    async def body() -> None:
        sim["s"] = UdpStreamer(recs, ("127.0.0.1", mon.links[0].local_address[1]), speed=4.0)
        await sim["s"].run()
        await asyncio.sleep(0.3)

    got: list[bytes] = []
    try:
        asyncio.run(with_monitor(mon, body))
        got.extend(drain(gcs))
    finally:
        gcs.close()
    return mon, statustexts(got) + statustexts(sim["s"].received)


def named_sys1(tmp_path: Path, **kw: object) -> MonitorConfig:
    cfg = health_only_config(tmp_path, **kw)
    return MonitorConfig(**{**cfg.__dict__, "aircraft": {"1": AircraftEntry(cfg.aircraft["1"].profile, "test 1")}})


@pytest.mark.parametrize("workers", [0, 2])  # 2: the worker's router lists it, the ingest drops it
def test_a_stranger_is_listed_not_diagnosed_and_never_in_a_statustext(two_frozen: Path, tmp_path: Path,
                                                                     workers: int) -> None:
    mon, texts = run_live(named_sys1(tmp_path), tmp_path / "a.jsonl", records(two_frozen), workers)
    assert sorted(mon.router.aircraft) == [1]
    assert 42 in mon.router.not_diagnosed and mon.links[0].counters.foreign > 0
    assert [w for w in mon.warnings if "sys42" in w] == [
        "sys42 is not in the monitor config's [aircraft]: not diagnosed (adopt_unknown = true diagnoses it)"]
    ev = read_jsonl(tmp_path / "a.jsonl")
    assert frozen_raised(ev, 1) and not [e for e in ev if e["sysid"] == 42]
    assert any("sys1" in t for _s, _v, t, _g in texts)  # the alarm path works ...
    assert not [t for _s, _v, t, _g in texts if "sys42" in t]  # ... and says nothing about sys42


def test_a_stranger_is_adopted_with_adopt_unknown(two_frozen: Path, tmp_path: Path) -> None:
    mon, texts = run_live(named_sys1(tmp_path, adopt_unknown=True), tmp_path / "a.jsonl", records(two_frozen))
    assert sorted(mon.router.aircraft) == [1, 42] and 42 not in mon.router.not_diagnosed
    assert frozen_raised(read_jsonl(tmp_path / "a.jsonl"), 42)
    assert any("sys42" in t for _s, _v, t, _g in texts)


def test_adopt_unknown_defaults_to_true_only_without_aircraft() -> None:
    named = MonitorConfig(aircraft={"1": AircraftEntry("banshee")})
    assert named.adopts(1) and not named.adopts(42)
    assert MonitorConfig().adopts(42)
    assert not MonitorConfig(adopt_unknown=False).adopts(42)


def test_replay_lists_a_stranger_in_the_report_and_diagnoses_only_the_named(two_frozen: Path, tmp_path: Path) -> None:
    from groundfdi.replay import replay

    res = replay(two_frozen, config=named_sys1(tmp_path))
    rep = res.report
    assert [a["sysid"] for a in rep["aircraft"]] == [1]
    assert rep["not_diagnosed"] == [{"sysid": 42, "mav_type": "FIXED_WING"}]
    assert not [e for e in res.events if e["sysid"] == 42] and frozen_raised(res.events, 1)
