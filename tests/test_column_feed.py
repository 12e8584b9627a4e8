"""The onboard replay on whole columns (``column_feed``) gives what feeding every sample one at a
time (``Aircraft.handle_samples``) gives: the same events, the same series at every step, the same
link counters; the samples it leaves out are ones no step reads; and a value outside its range in a
raw sample the thinning drops is still counted and reported."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from logtools import fixed_wing_ulog

from groundfdi.aircraft import Aircraft
from groundfdi.column_feed import plan
from groundfdi.profile import load_profile
from groundfdi.replay import replay
from groundfdi.signals import SIGNALS, SignalState
from groundfdi.sim.onboard_logs import tlog_to_onboard
from groundfdi.telemetry.onboard import Decimator, open_onboard
from groundfdi.telemetry.tlog import tlog_records

LOGS = Path(__file__).resolve().parent.parent / "replay_logs"


def per_sample(self: Aircraft, cols, t0, sink=None, progress=None) -> int:
    """The reference: every fed sample through ``handle_samples``."""
    for t, src, updates in cols.samples():
        evs = self.handle_samples(src, t, updates, t - t0)
        if evs and sink is not None:
            sink(evs)
    self.link.out_of_order += cols.out_of_order
    return len(cols)


def both(monkeypatch, path: Path, airframe: str):
    a = replay(path, airframe=airframe, record_series=True)
    with monkeypatch.context() as m:
        m.setattr(Aircraft, "handle_columns", per_sample)
        b = replay(path, airframe=airframe, record_series=True)
    return a, b


def health_only(tmp_path: Path, base: str) -> str:
    text = (LOGS.parent / "configs" / f"{base}.toml").read_text().split("[pipelines")[0]
    p = tmp_path / f"{base}-health.toml"
    p.write_text(text + '\n[pipelines]\nrun = ["health"]\n')
    return str(p)


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """A stretch of each onboard replay_log with its fault (or its start), as .bin and .ulg."""
    d = tmp_path_factory.mktemp("columns")
    out = {}
    for name, profile, sysid, start, span in (("banshee_step", "banshee", 1, 40.0, 25.0),
                                              ("airdata_table2", "citation", 2, 0.0, 18.0),
                                              ("vireo_left_stuck_turn", "vireo", 3, 30.0, 25.0)):
        recs = tlog_records(LOGS / f"{name}.tlog")
        t0 = recs[0][0] + start
        tl = d / f"{name}.tlog"
        tl.write_bytes(b"".join(struct.pack(">Q", int(round(t * 1e6))) + f for t, f in recs
                                if t0 <= t <= t0 + span))
        kind = load_profile(profile).telemetry.airspeed_kind
        out[name] = (profile, {k: tlog_to_onboard(tl, d / f"{name}.{s}", k, sysid, kind)
                               for k, s in (("dataflash", "bin"), ("ulog", "ulg"))})
    return out


@pytest.mark.parametrize("kind", ["dataflash", "ulog"])
@pytest.mark.parametrize("name", ["banshee_step", "airdata_table2", "vireo_left_stuck_turn"])
def test_columns_give_what_sample_by_sample_gives(flights, monkeypatch, name, kind):
    profile, files = flights[name]
    a, b = both(monkeypatch, files[kind], profile)
    assert a.events == b.events
    if name != "banshee_step":  # (the pitot step comes later than this stretch)
        assert any(e["state"] == "raised" and e["severity"] == "critical" for e in a.events), name
    ra, rb = a.report["aircraft"][0], b.report["aircraft"][0]
    assert ra["link"] == rb["link"] and ra["diagnosis_off"] == rb["diagnosis_off"]
    assert a.report["messages"] == b.report["messages"] > 1000
    sa, sb = a.series[ra["sysid"]], b.series[rb["sysid"]]
    assert sa.keys() == sb.keys()
    for pipe in sa:
        assert sa[pipe].keys() == sb[pipe].keys(), pipe
        assert sa[pipe]["t"].size > 100, pipe
        for k in sa[pipe]:
            assert np.array_equal(sa[pipe][k], sb[pipe][k], equal_nan=True), (pipe, k)


@pytest.mark.parametrize("kind", ["dataflash", "ulog"])
def test_health_alone_reads_few_samples_and_sees_the_same(flights, monkeypatch, tmp_path, kind):
    _profile, files = flights["banshee_step"]
    prof = health_only(tmp_path, "banshee")
    a, b = both(monkeypatch, files[kind], prof)
    assert a.events == b.events and a.report["aircraft"][0]["link"] == b.report["aircraft"][0]["link"]
    assert np.array_equal(a.series[1]["health"]["frozen_airspeed_s"], b.series[1]["health"]["frozen_airspeed_s"],
                          equal_nan=True)
    # what reached the aircraft: the airspeed (its trigger), attitude and GPS (what it reads), not the rest
    ac0 = Aircraft(1, load_profile(prof))
    log = open_onboard(files[kind], kind, lambda _l: (ac0.profile.telemetry, ac0.design_rates()))
    pl = plan(log.columns, ac0.pipelines, ac0._ticked, ac0._by_trigger, (), ac0._next_tick)
    fed_sources = {log.columns.names[j] for j in log.columns.src[pl.kept].tolist()}
    assert len(pl.kept) < 0.7 * len(log.columns)
    assert not fed_sources & {"IMU", "BARO", "RPM", "XKF1", "sensor_combined", "vehicle_air_data", "rpm",
                              "vehicle_local_position"}


def ulog_with_imu_spikes(path: Path, spikes: list[int]) -> tuple[Path, np.ndarray]:
    """20 s of level flight: attitude, airspeed and GPS at 10-25 Hz, the IMU at 250 Hz with
    ``spikes`` (sample indices) at 1000 m/s^2 (beyond the 160 m/s^2 any IMU reads)."""
    w = fixed_wing_ulog()
    rng = np.random.default_rng(11)
    t_imu = 1.0 + np.arange(5000) * 0.004 + rng.normal(0, 1e-4, 5000)
    bad = set(spikes)
    events = [(1.0 + i * 0.04, "a", i) for i in range(500)] + [(1.0 + i * 0.2, "g", i) for i in range(100)] + \
             [(float(x), "i", i) for i, x in enumerate(t_imu)]
    for t, what, i in sorted(events):
        us = t * 1e6
        if what == "a":
            w.write("vehicle_attitude", us, 1.0, 0.0, 0.0, 0.0)
            w.write("airspeed", us, 20.0 + 0.3 * math.sin(i * 0.7), 20.5)
        elif what == "g":
            w.write("vehicle_gps_position", us, 471000000, 82000000, 500000, 21.0, 1.0, 3)
        else:
            w.write("sensor_combined", us, 0.0, 0.0, 0.0, 0.1, 0.0, 1000.0 if i in bad else -9.8)
    path.write_bytes(w.getvalue())
    return path, t_imu


def test_a_spike_in_a_thinned_away_250hz_imu_sample_is_still_reported(tmp_path):
    prof = health_only(tmp_path, "banshee")
    rates = Aircraft(1, load_profile(prof)).design_rates()
    # the 250 Hz IMU goes to the aircraft at 50 Hz (nothing the health pipeline runs declares more):
    # three spikes in samples the thinning drops, within the out-of-range window (3 in 10 s)
    _, t_imu = ulog_with_imu_spikes(tmp_path / "probe.ulg", [])
    keep = Decimator({"sensor_combined": 50.0}).mask("sensor_combined", t_imu)
    dropped = np.flatnonzero(~keep)
    spikes = [int(dropped[dropped > k][0]) for k in (1500, 2000, 2500)]
    assert rates.get("az", 50.0) == 50.0 and not keep[spikes].any()
    path, _ = ulog_with_imu_spikes(tmp_path / "spikes.ulg", spikes)
    res = replay(path, airframe=prof)
    link = res.report["aircraft"][0]["link"]
    warn = [e for e in res.events if e["fault"] == "signal_out_of_range" and e["state"] == "raised"]
    assert link["rejected_values"] == {"az": 3}
    assert len(warn) == 1 and warn[0]["sensor"] == "az"
    # as the same log fed whole, sample by sample (nothing thinned): the same warning, within a second
    ac = Aircraft(1, load_profile(prof))
    log = open_onboard(path, "ulog", lambda _l: (ac.profile.telemetry, dict.fromkeys(SIGNALS, 1000.0)))
    events = [e for t, src, u in log.samples for e in ac.handle_samples(src, t, u, t - log.start_s)]
    ref = [e for e in events if e.fault == "signal_out_of_range" and e.state == "raised"]
    assert ac.sig.rejected == {"az": 3} and len(ref) == 1 and ref[0].sensor == "az"
    assert abs(ref[0].time_boot_s - warn[0]["time_boot_s"]) <= 1.0


class Reads(dict):
    """A dict that remembers which keys were read."""

    def __init__(self, *a, seen: set[str]) -> None:
        super().__init__(*a)
        self.seen = seen

    def __getitem__(self, k):
        self.seen.add(k)
        return super().__getitem__(k)

    def get(self, k, default=None):
        self.seen.add(k)
        return super().get(k, default)

    def __contains__(self, k):
        self.seen.add(k)
        return super().__contains__(k)


def test_health_reads_only_what_it_declares():
    prof = load_profile("banshee")
    ac = Aircraft(1, prof)
    health = next(p for p in ac.pipelines if p.name == "health")
    seen: set[str] = set()
    sig = SignalState()
    sig.value = Reads({n: 0.5 * (s.lo + s.hi) for n, s in SIGNALS.items()}, seen=seen)
    sig.time = Reads(dict.fromkeys(SIGNALS, 0.0), seen=seen)
    sig.value["groundspeed"] = 30.0
    sig.rejected = {"az": 4, "airspeed": 1}
    for t in np.arange(0.0, 30.0, 0.04):  # in flight, the airspeed frozen, then the inputs ageing out
        sig.time["airspeed"] = sig.time["groundspeed"] = min(t, 12.0)
        health.step(float(t), sig)
    assert seen and seen <= set(health.reads)


def test_ticks_of_a_time_ordered_log_are_the_sample_by_sample_ticks():
    """The searchsorted path for time that never goes back gives the loop's ticks (the loop is what
    ``Aircraft._apply`` does per sample)."""
    from groundfdi.column_feed import tick_positions

    rng = np.random.default_rng(2)
    t = np.cumsum(rng.exponential(0.07, 3000))
    t[500:520] = t[500]  # equal times
    fast, nt = tick_positions(t, -math.inf)
    shuffled = t.copy()
    shuffled[[10, 11]] = shuffled[[11, 10]]  # one step back: the loop
    slow, _ = tick_positions(shuffled, -math.inf)
    ref, due = [], -math.inf
    for i, x in enumerate(t.tolist()):
        if x >= due or x < due - 2.0:
            due = x + 1.0
            ref.append(i)
    assert fast == ref and nt == due and len(ref) > 100
    assert slow[:1] == [0] and len(slow) == len(ref)


def test_progress_is_reported_while_feeding(tmp_path):
    calls: list[int] = []
    res = replay(LOGS / "banshee_step.ulg", airframe=health_only(tmp_path, "banshee"), progress=calls.append)
    n = res.report["messages"]
    assert n > 16384 and len(calls) >= 2 and calls == sorted(calls) and calls[-1] == n
    assert 0 < res.report["read_stats"]["consumed"] < n


@pytest.mark.parametrize("kind", ["dataflash", "ulog"])
def test_calibration_records_from_the_columns_what_sample_by_sample_gives(flights, kind):
    """``calibrate``'s driver on an onboard log (``record_log``: ``handle_columns`` and
    ``Columns.updates``) against every sample through ``handle_samples``, the stored values of the
    asked signals collected after each."""
    from groundfdi.calibrate.driver import record_log, signal_stream
    from groundfdi.router import Router

    profile, files = flights["banshee_step"]
    prof = load_profile(profile)
    wanted = ("airspeed", "pitch", "groundspeed", "az")
    got = record_log(files[kind], prof, wanted)
    router = Router(airframe=prof.name, record_series=True)
    ac = router.aircraft_for(1, "FIXED_WING", "")
    log = open_onboard(files[kind], kind, lambda _l: (ac.profile.telemetry, ac.design_rates()))
    seen: dict[str, tuple[list[float], list[float]]] = {}
    for t, src, updates in log.samples:
        ac.handle_samples(src, t, updates, t - log.start_s)
        for n in wanted:
            tn = ac.sig.time.get(n)
            if tn is not None and (n not in seen or seen[n][0][-1] != tn):
                seen.setdefault(n, ([], []))[0].append(tn)
                seen[n][1].append(ac.sig.value[n])
    ref_series = ac.series_arrays()
    ref = signal_stream({k: (np.asarray(a), np.asarray(b)) for k, (a, b) in seen.items()})
    assert len(got.signals) == 1 and got.signals[0][1] == ref[1] == sorted(wanted)
    for k in (0, 2, 3):  # times, signal index, values
        assert got.signals[0][k].size > 500 and np.array_equal(got.signals[0][k], ref[k], equal_nan=True), k
    assert got.series.keys() == ref_series.keys()
    for pipe in ref_series:
        assert ref_series[pipe]["t"].size > 100
        for k in ref_series[pipe]:
            assert np.array_equal(got.series[pipe][k], ref_series[pipe][k], equal_nan=True), (pipe, k)
