"""A pipeline that skips the steps it does not need (``Pipeline.quiet_steps``, the health pipeline's
not-frozen steps) reports exactly what stepping every time reports: the same events, the same
final state; on the replay_logs onboard files and on seeded flights built to put frozen, stale and
on-the-ground stretches, a NaN and an out-of-range spike of a 250 Hz topic where the skipping and
the thinning act."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from logtools import fixed_wing_ulog

from groundfdi.aircraft import Aircraft
from groundfdi.column_feed import plan
from groundfdi.pipelines.health import HealthPipeline
from groundfdi.profile import load_profile
from groundfdi.replay import replay
from groundfdi.signals import SignalState
from groundfdi.telemetry.onboard import Decimator, open_onboard

LOGS = Path(__file__).resolve().parent.parent / "replay_logs"


def health_only(tmp_path: Path, base: str, extra: str = "") -> str:
    text = (LOGS.parent / "configs" / f"{base}.toml").read_text().split("[pipelines")[0]
    p = tmp_path / f"{base}-health.toml"
    p.write_text(text + '\n[pipelines]\nrun = ["health"]\n' + extra)
    return str(p)




def state(res) -> dict:
    """What the report says and what the health pipeline holds at the end."""
    ac = res.router.aircraft[res.report["aircraft"][0]["sysid"]]
    health = next(p for p in ac.pipelines if p.name == "health")
    alarms = {k: (s.raised, s.active_since, s.inactive_since) for k, s in ac.alarms["health"].states.items()}
    return {"events": res.events, "link": res.report["aircraft"][0]["link"], "frozen_ref": health._frozen_ref,
            "series": health.series, "alarm_states": alarms, "next_full": health._next_full}


def same_as_every_step(monkeypatch, path: Path, airframe: str) -> tuple[dict, int]:
    """The column feed with the health pipeline's quiet steps and without (every step taken: what
    tests/test_column_feed.py checks against feeding each sample through ``handle_samples``)."""
    quiet = replay(path, airframe=airframe)
    with monkeypatch.context() as m:
        m.setattr(HealthPipeline, "quiet_steps", lambda *_a: None)
        ref = replay(path, airframe=airframe)
    a, b = state(quiet), state(ref)
    assert a == b
    return a, quiet.report["read_stats"]["consumed"]


@pytest.mark.parametrize("name,profile", [("banshee_step.ulg", "banshee"), ("vireo_left_stuck_turn.bin", "vireo")])
def test_replay_logs_onboard_files_give_the_same_with_skipped_steps(monkeypatch, name, profile):
    a, _ = same_as_every_step(monkeypatch, LOGS / name, profile)
    assert a["events"] and a["alarm_states"]


def flight(path: Path, spikes: list[int], nans: list[int]) -> Path:
    """120 s: attitude and airspeed at 25 Hz, GPS at 5 Hz, the IMU at 250 Hz (``spikes``: 1000 m/s^2,
    ``nans``: NaN, both in its az). The airspeed (seeded noise) freezes for 6 s at 20 s (an alarm, cleared
    after it), for 3 s at 45 s (none), for 6 s at 95 s on the ground (none); silent 3 s at 60 s (stale);
    the ground speed drops below the flight speed at 90 s."""
    w = fixed_wing_ulog()
    rng = np.random.default_rng(5)
    n_imu = 30000
    t_imu = 1.0 + np.arange(n_imu) * 0.004 + rng.normal(0, 1e-4, n_imu)
    az = np.full(n_imu, -9.8)
    az[spikes] = 1000.0
    az[nans] = np.nan
    ias = 30.0 + rng.normal(0, 0.3, 3000)
    for a, b in ((20.0, 26.0), (45.0, 48.0), (95.0, 101.0)):
        k = slice(int(a * 25), int(b * 25))
        ias[k] = ias[k.start] + rng.uniform(-5e-5, 5e-5, k.stop - k.start)  # within the tolerance
    events = [(1.0 + i * 0.04, "a", i) for i in range(3000)] + [(1.0 + i * 0.2, "g", i) for i in range(600)] + \
             [(float(x), "i", i) for i, x in enumerate(t_imu)]
    for t, what, i in sorted(events):
        us = t * 1e6
        if what == "a":
            w.write("vehicle_attitude", us, 1.0, 0.0, 0.0, 0.0)
            if not 60.0 <= t - 1.0 < 63.0:
                w.write("airspeed", us, float(ias[i]), float(ias[i]) + 0.5)
        elif what == "g":
            w.write("vehicle_gps_position", us, 471000000, 82000000, 500000, 30.0 if t < 91.0 else 5.0, 1.0, 3)
        else:
            w.write("sensor_combined", us, 0.0, 0.0, 0.0, 0.1, 0.0, float(az[i]))
    path.write_bytes(w.getvalue())
    return path


def test_frozen_stale_and_on_the_ground_stretches_give_the_same_with_skipped_steps(monkeypatch, tmp_path):
    prof = health_only(tmp_path, "banshee")
    # three spikes and a NaN in IMU samples the thinning to 50 Hz drops, within 10 s (3 in 10 s: a warning)
    t_imu = 1.0 + np.arange(30000) * 0.004
    keep = Decimator({"sensor_combined": 50.0}).mask("sensor_combined", t_imu)
    dropped = np.flatnonzero(~keep)
    spikes = [int(dropped[dropped > k][0]) for k in (5000, 6000, 7000)]
    nans = [int(dropped[dropped > 6500][0])]
    path = flight(tmp_path / "stretches.ulg", spikes, nans)
    a, consumed = same_as_every_step(monkeypatch, path, prof)
    raised = [(e["fault"], e["sensor"], round(e["t"])) for e in a["events"] if e["state"] == "raised"]
    cleared = [(e["fault"], round(e["t"])) for e in a["events"] if e["state"] == "cleared"]
    assert ("airspeed_sensor", "airspeed", 24) in raised  # frozen 20 s + 4 s in flight
    assert ("airspeed_sensor", 29) in cleared  # moving again at 26 s, + 3 s
    assert [r for r in raised if r[0] == "airspeed_sensor"] == [("airspeed_sensor", "airspeed", 24)]
    assert ("signal_out_of_range", "az", 29) in raised and a["link"]["rejected_values"] == {"az": 3}
    # the skipping fed a fraction of what stepping every time reads
    assert consumed < 0.25 * 3000


def test_health_steps_once_a_second_in_a_quiet_flight_and_at_every_sample_of_a_frozen_one(tmp_path):
    prof = load_profile(health_only(tmp_path, "banshee"))
    path = flight(tmp_path / "stretches.ulg", [], [])
    ac = Aircraft(1, prof)
    health = ac.pipelines[0]
    log = open_onboard(path, "ulog", lambda _l: (ac.profile.telemetry, ac.design_rates()))
    cols = log.columns
    pl = plan(cols, ac.pipelines, ac._ticked, ac._by_trigger, (), ac._next_tick, {health: ac.alarms["health"]})
    t_steps = cols.t[[i for i, f in zip(pl.kept, pl.fires, strict=True) if health in f]] - log.start_s
    quiet = (t_steps > 2.0) & (t_steps < 19.5)
    assert 15 <= np.count_nonzero(quiet) <= 19  # once a second (of 25 airspeed samples a second)
    frozen = (t_steps >= 24.0) & (t_steps < 26.0)
    assert np.count_nonzero(frozen) >= 0.9 * 50  # every sample while the alarm is raised
    assert pl.resume and all(isinstance(v, list) for v in pl.resume.values())


@pytest.mark.parametrize("seed", range(6))
def test_quiet_steps_and_resume_are_stepping_every_time(seed):
    """On random streams (frozen runs, gaps, the ground speed crossing the flight speed, times
    jumping back and far ahead): the needed steps plus ``resume`` give every step's events and
    the final state."""
    rng = np.random.default_rng(seed)
    prof = load_profile("banshee")
    n = 2500
    t = np.cumsum(rng.choice([0.04, 0.04, 0.04, 0.3, 2.5], n, p=[0.9, 0.05, 0.03, 0.015, 0.005]))
    t[rng.integers(100, n, 3)] -= 5.0  # clock steps back
    v = np.round(30.0 + np.cumsum(rng.normal(0, 0.5, n)) * (rng.random(n) < 0.3), 2)
    for start in rng.integers(0, n - 300, 6):
        v[start:start + rng.integers(20, 300)] = v[start]  # frozen runs, some long enough for an alarm
    gs = np.where(rng.random(n) < 0.995, 30.0, 5.0)  # now and then on the ground
    gs_t = t - np.where(rng.random(n) < 0.995, 0.1, 3.0)  # the ground speed now and then stale
    v_t = t - np.where(rng.random(n) < 0.995, 0.0, 2.5)  # the airspeed now and then stale

    def run(skip: bool) -> tuple[list, dict, dict, dict]:
        ac = Aircraft(1, prof)
        health = next(p for p in ac.pipelines if p.name == "health")
        alarms = ac.alarms["health"]
        needed, resume = np.ones(n, dtype=bool), {}
        if skip:
            q = health.quiet_steps(t, lambda s: {"airspeed": (v, v_t), "groundspeed": (gs, gs_t)}.get(
                s, (np.full(n, np.nan), np.full(n, -np.inf))), alarms)
            assert q is not None
            needed, resume = q.needed, q.resume
            assert 0 < np.count_nonzero(needed) < n
        sig = SignalState()
        events = []
        for k in range(n):
            if not needed[k]:
                continue
            if k in resume:
                health.resume(resume[k])
            sig.value.update(airspeed=float(v[k]), groundspeed=float(gs[k]))
            sig.time.update(airspeed=float(v_t[k]), groundspeed=float(gs_t[k]), roll=float(t[k]),
                            pitch=float(t[k]))
            sig.rejected["az"] = k // 400
            out = health.step(float(t[k]), sig)
            events += alarms.update(out, False, "", float(t[k]), float(t[k]))
        if n in resume:
            health.resume(resume[n])
        states = {k: (s.raised, s.active_since, s.inactive_since) for k, s in alarms.states.items()}
        return events, dict(health._frozen_ref), dict(health.series), states

    fast, ref = run(True), run(False)
    assert fast == ref
    assert any(e.fault == "airspeed_sensor" and e.state == "raised" for e in ref[0])
    assert any(e.fault == "airspeed_sensor" and e.state == "cleared" for e in ref[0])


@pytest.mark.parametrize("seed", range(4))
def test_frozen_references_on_whole_arrays_are_frozen_update_sample_by_sample(seed):
    """Values creeping by less than the tolerance, then back within it of the reference but not of
    the sample before; gaps (no value) and stretches on the ground."""
    from groundfdi.pipelines.health import frozen_references, frozen_update

    rng = np.random.default_rng(seed)
    n, tol = 4000, 0.1
    t = np.cumsum(rng.uniform(0.01, 0.05, n))
    v = np.cumsum(rng.choice([0.0, 0.06, -0.06, 0.15, -0.3], n, p=[0.4, 0.2, 0.2, 0.1, 0.1]))
    ok = rng.random(n) < 0.97
    flying = rng.random(n) < 0.98
    ref_v, ref_t, frozen_for = frozen_references(t, np.where(ok, v, np.nan), ok, flying, tol)
    ref = None
    kept = 0
    for k in range(n):
        if not ok[k]:
            ref = None
            assert np.isnan(ref_v[k]) and np.isnan(frozen_for[k])
            continue
        new, f = frozen_update(ref, float(v[k]), float(t[k]), bool(flying[k]), tol)
        kept += new is ref
        ref = new
        assert (ref_v[k], ref_t[k], frozen_for[k]) == (ref[0], ref[1], f), k
    assert kept > 0.2 * n  # (the stretches within the tolerance were there)
