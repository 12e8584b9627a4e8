"""The ``elevons`` pipeline on seeded simulated Vireo flights (groundfdi.sim.vireo fast
path, light Dryden turbulence): Table-4-like stuck elevons, a fault-free flight,
staleness, sample-rate changes, reboots."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from groundfdi.events import Verdict
from groundfdi.pipelines.elevons import ElevonsParams, ElevonsPipeline
from groundfdi.profile import ProfileError, load_profile
from groundfdi.signals import SignalState
from groundfdi.sim.vireo import VireoFlight, scenario_params, simulate_vireo

SIGNALS = ("elevon_left", "elevon_right", "roll", "p", "r")


@pytest.fixture(scope="module")
def profile() -> Any:
    return load_profile("vireo")


def drive(pl: ElevonsPipeline, t: np.ndarray, c: dict[str, np.ndarray],
          drop: tuple[float, float] | None = None, time_offset: float = 0.0
          ) -> tuple[dict[str, tuple[float, Verdict]], list[dict[str, float]]]:
    """Feed the contract signals sample by sample; ``drop`` = (t0, t1) withholds the
    elevon commands in that window. Returns the first active verdict per fault and
    the series after every step."""
    sig = SignalState()
    first: dict[str, tuple[float, Verdict]] = {}
    series = []
    for k in range(len(t)):
        tk = float(t[k]) + time_offset
        for n in SIGNALS:
            if drop and drop[0] <= t[k] < drop[1] and n.startswith("elevon"):
                continue
            sig.value[n] = float(c[n][k])
            sig.time[n] = tk
        for v in pl.step(tk, sig):
            if v.active and v.fault not in first:
                first[v.fault] = (float(t[k]), v)
        series.append(dict(pl.series, stale=float(pl.stale)))
    return first, series


_RUNS: dict[str, Any] = {}


def flown(name: str) -> Any:
    if name not in _RUNS:
        _RUNS[name] = simulate_vireo(scenario_params(name))
    return _RUNS[name]


def test_profile_loads_with_the_papers_numbers(profile: Any) -> None:
    p = profile.pipelines["elevons"]
    assert isinstance(p, ElevonsParams)
    assert "health" in profile.run and "elevons" in profile.run
    assert p.priors == [0.98, 0.01, 0.01] and p.gate == 0.08 and p.floor == 0.01
    assert p.res_weights == [1.0, 0.0, 36.0] and p.parity_threshold == 12.5
    assert profile.telemetry.elevon_left.channel == 1 and profile.telemetry.elevon_right.channel == 2


def test_check_profile_refuses_missing_pwm_map_and_unstable_model(profile: Any, tmp_path: Any) -> None:
    text = open(profile.path).read()
    bad = tmp_path / "nomap.toml"
    bad.write_text(text.replace("elevon_right = {", "# elevon_right = {"))
    with pytest.raises(ProfileError, match="elevon_right"):
        load_profile(bad)
    unstable = tmp_path / "unstable.toml"
    unstable.write_text(text.replace("[-3.99, -11.3, 2.5, 0.0]", "[-3.99, 11.3, 2.5, 0.0]"))
    with pytest.raises(ProfileError, match="stable"):
        load_profile(unstable)
    short = tmp_path / "short.toml"
    short.write_text(text.replace("b_lat = [-0.49, -201.0, -9.61, 0.0]", "b_lat = [-0.49, -201.0]"))
    with pytest.raises(ProfileError, match="b_lat"):
        load_profile(short)


@pytest.mark.parametrize("name", ["vireo_right_stuck_m5_level", "vireo_right_stuck_m6_level",
                                  "vireo_left_stuck_level", "vireo_right_stuck_m7_turn"])
def test_table4_like_points_are_detected_within_9_s(profile: Any, name: str) -> None:
    """Table 4 test points: the MMAE selects a stuck model within t̄_det = 9 s of the
    injection; in straight-and-level legs it is the right one and its position
    estimate is on the right side of the trim (measured errors in docs/elevons.md)."""
    run = flown(name)
    truth = run.faults[0]
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    first, series = drive(pl, run.t, run.contract())
    stuck = {f: tv for f, tv in first.items() if f.endswith("_elevon_stuck")}
    assert stuck, "no stuck elevon selected"
    t_first = min(tv[0] for tv in stuck.values())
    assert truth.t_start <= t_first <= truth.t_start + 9.0
    if "level" in name:
        # the first selection is the stuck elevon (later flips: docs/elevons.md, "Isolation")
        assert min(stuck, key=lambda f: stuck[f][0]) == truth.fault
        side = "left" if truth.fault.startswith("left") else "right"
        est_end = series[-1][f"stuck_{side}_deg"]
        assert abs(est_end - truth.magnitude) < 1.0  # 35 s after the fault
        v = stuck[truth.fault][1]
        assert v.severity == "critical" and v.sensor == f"elevon_{side}"
        assert v.estimate["position_deg"] < -1.0  # trim is −1°, the stuck positions below it
        assert len(v.short) <= 30


def test_turn_point_is_isolated_first_to_the_right_elevon(profile: Any) -> None:
    """Right elevon stuck at -7° in a banked turn (FLT33 T5/T6, registered seed 5): the
    right-stuck model is selected before (or without) the left-stuck one. With δe constant
    the two hypotheses are indistinguishable in the lateral data; the simulator's pitch
    loop now moves δe (docs/elevons.md, "Isolation": other seeds of the turn points
    still pick the other elevon first for 0.2-1 s in 4 of 9 flights)."""
    run = flown("vireo_right_stuck_m7_turn")
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    first, _ = drive(pl, run.t, run.contract())
    assert "left_elevon_stuck" not in first or first["left_elevon_stuck"][0] > first["right_elevon_stuck"][0]


def test_fault_free_flight_raises_nothing(profile: Any) -> None:
    run = flown("vireo_nominal")  # 120 s, light turbulence, turns
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    first, series = drive(pl, run.t, run.contract())
    assert "left_elevon_stuck" not in first and "right_elevon_stuck" not in first
    s = series[-1]
    assert s["delay_states"] == 4.0 and s["rate_hz"] == pytest.approx(92.0, rel=1e-3)
    for name, thr in ElevonsPipeline.thresholds.items():
        assert name in s and thr in s
    assert min(x["prob_nominal"] for x in series[100:]) > 0.5


def test_papers_gain_selects_a_stuck_model_in_light_turbulence(profile: Any) -> None:
    """Why the profile's gain is not the paper's 0.04 (docs/elevons.md)."""
    run = flown("vireo_nominal")
    params = dataclasses.replace(profile.pipelines["elevons"], gain=0.04)
    first, _ = drive(ElevonsPipeline(params, profile), run.t, run.contract())
    assert "left_elevon_stuck" in first or "right_elevon_stuck" in first


def test_stale_commands_pause_and_resume_cleanly(profile: Any) -> None:
    run = flown("vireo_nominal")
    n = int(60 * 92)
    t, c = run.t[:n], {k: v[:n] for k, v in run.contract().items()}
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    sig = SignalState()
    stale_seen, verdicts_while_stale, after = False, 0, []
    for k in range(n):
        tk = float(t[k])
        for name in SIGNALS:
            if 20.0 <= tk < 23.0 and name.startswith("elevon"):
                continue
            sig.value[name] = float(c[name][k])
            sig.time[name] = tk
        out = pl.step(tk, sig)
        if pl.stale:
            stale_seen = True
            verdicts_while_stale += len(out)
            assert "SERVO_OUTPUT_RAW" in pl.stale_reason
        elif tk > 23.0:
            after.append((tk, out))
    assert stale_seen and verdicts_while_stale == 0
    # back after the warm-up, without a fault verdict
    t_back = next(tk for tk, out in after if out)
    assert 23.0 + 0.9 <= t_back <= 23.0 + 1.2
    assert not any(v.active and v.fault.endswith("stuck") for _, out in after for v in out)


def test_delay_states_follow_a_46_hz_log_and_a_rate_change(profile: Any) -> None:
    run = simulate_vireo(VireoFlight(duration_s=40.0, seed=11, telemetry_hz=46.0))
    c = run.contract()
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    _, series = drive(pl, run.t, c)
    assert series[-1]["delay_states"] == 2.0 and series[-1]["rate_hz"] == pytest.approx(46.0, rel=1e-3)
    # 92 Hz first, then every second sample: the filters are rebuilt at 46 Hz
    fast = flown("vireo_nominal")
    fc = fast.contract()
    n1 = 30 * 92
    idx = np.r_[np.arange(n1), np.arange(n1, 60 * 92, 2)]
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    first, series = drive(pl, fast.t[idx], {k: v[idx] for k, v in fc.items()})
    assert series[n1 - 1]["delay_states"] == 4.0
    assert series[-1]["delay_states"] == 2.0 and pl.rebuilds == 1
    assert not any(f.endswith("stuck") for f in first)


def test_reboot_restarts_from_the_priors(profile: Any) -> None:
    run = flown("vireo_right_stuck_m5_level")
    c = run.contract()
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    first, _ = drive(pl, run.t, c)
    assert pl.series["prob_right"] > 0.5
    # the clock goes back to the start: a reboot, everything from the priors
    sig = SignalState()
    for name in SIGNALS:
        sig.value[name] = float(c[name][0])
        sig.time[name] = 0.5
    assert pl.step(0.5, sig) == []
    assert pl.probabilities.tolist() == [0.98, 0.01, 0.01]
    assert pl.mmae is None and not pl.stale


def test_duplicates_and_out_of_order_samples_are_ignored(profile: Any) -> None:
    run = flown("vireo_nominal")
    c = run.contract()
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    n = 400
    drive(pl, run.t[:n], {k: v[:n] for k, v in c.items()})
    before = dict(pl.series)
    sig = SignalState()
    for name in SIGNALS:
        sig.value[name] = 1.0  # nonsense values at old times must not enter the filters
        sig.time[name] = float(run.t[n - 1])
    assert pl.step(float(run.t[n - 1]), sig) == []
    assert pl.step(float(run.t[n - 3]), sig) == []
    assert pl.series == before


def test_stuck_fault_estimate_from_a_flight_with_pitch_activity() -> None:
    """Isolation where the symmetric part of the commands moves: the design model in
    closed loop with a pitch loop (methods.lateral_model.simulate_closed_loop)."""
    from groundfdi.methods.lateral_model import (
        RIGHT,
        LateralModel,
        SyntheticFlight,
        rectangle_schedule,
        simulate_closed_loop,
    )
    from groundfdi.methods.mmae import MMAE

    prof = load_profile("vireo")
    p = prof.pipelines["elevons"]
    model = LateralModel.from_aileron(p.a_lat, p.b_lat)
    flight = SyntheticFlight(duration=60.0, roll_schedule=rectangle_schedule(3, 12, 5, math.radians(25)),
                             fault=(RIGHT, 30.0, math.radians(-6.0)), seed=3)
    o = simulate_closed_loop(model, [[-5.487, -12.86], [13.85, -5.688]], [-185.7, -24.52], flight)
    mm = MMAE(model, 1 / 92, p.settings())
    cmd = np.array([o["cmd_left"][0], o["cmd_right"][0]])
    mm.initialise(cmd, o["p"][0], o["r"][0], o["phi"][0])
    probs = []
    for k in range(len(o["t"])):
        mm.step(np.array([o["cmd_left"][k], o["cmd_right"][k]]), o["p"][k], o["r"][k], o["phi"][k])
        probs.append(mm.probabilities.copy())
    pr = np.array(probs)
    t = o["t"]
    assert pr[t < 30, 1:].max() < 0.5
    det = t[(t >= 30) & (pr[:, 2] > 0.5)]
    assert det.size and det[0] - 30 < 9.0
    assert pr[:, 1].max() < 0.5
    assert math.degrees(mm.stuck_position[1]) == pytest.approx(-6.0, abs=1.0)


def test_end_to_end_through_a_tlog_replay(tmp_path: Any) -> None:
    """Simulated tlog -> decoder (SERVO_OUTPUT_RAW PWM map) -> pipeline -> alarm events."""
    import json

    from groundfdi.replay import replay
    from groundfdi.sim import simulate

    log, truth_path = simulate("vireo_right_stuck_m5_level", tmp_path / "r5.tlog")
    truth = json.loads(truth_path.read_text())["faults"][0]
    result = replay(log, airframe="vireo", record_series=True)
    (ac,) = result.report["aircraft"]
    assert "elevons" in ac["pipelines"]
    raised = [e for e in ac["events"] if e["state"] == "raised" and e["pipeline"] == "elevons"]
    stuck = [e for e in raised if e["fault"].endswith("_elevon_stuck")]
    assert stuck and stuck[0]["fault"] == truth["fault"] == "right_elevon_stuck"
    assert truth["t_start"] <= stuck[0]["t"] <= truth["t_start"] + 9.0
    assert stuck[0]["sensor"] == "elevon_right" and "position_deg" in stuck[0]["estimate"]
    assert all(e["t"] >= truth["t_start"] for e in raised)
    (series,) = result.series.values()
    s = series["elevons"]
    assert s["delay_states"][-1] == 4.0 and s["prob_right"][-1] > 0.5


def test_too_slow_attitude_is_stale_not_a_crash(profile: Any) -> None:
    """At 1 Hz the 5 rad/s Bessel filters would sit above the Nyquist frequency."""
    pl = ElevonsPipeline(profile.pipelines["elevons"], profile)
    sig = SignalState()
    for k in range(60):
        for name in SIGNALS:
            sig.value[name] = 0.0
            sig.time[name] = float(k)
        assert pl.step(float(k), sig) == []
    assert pl.stale and "too slow" in pl.stale_reason
