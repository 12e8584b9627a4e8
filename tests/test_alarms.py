from groundfdi.alarms import PipelineAlarms
from groundfdi.events import Verdict


def v(active: bool) -> list[Verdict]:
    return [Verdict("airspeed_sensor", "airspeed", active, "critical", "pitot", short="+5m/s")]


def run(al: PipelineAlarms, pattern: list[bool], dt: float = 0.1, stale_at: set[int] = frozenset()):
    out = []
    for i, a in enumerate(pattern):
        out += al.update(v(a), i in stale_at, "no GPS", i * dt, i * dt)
    return out


def test_raise_hysteresis_needs_sustained_activity():
    al = PipelineAlarms(1, "airspeed", raise_after_s=0.5, clear_after_s=1.0)
    # 4 active samples (0.3 s) then off: never raised
    assert run(al, [True] * 4 + [False] * 5) == []
    al = PipelineAlarms(1, "airspeed", raise_after_s=0.5, clear_after_s=1.0)
    ev = run(al, [True] * 7)
    assert [e.state for e in ev] == ["raised"]
    assert abs(ev[0].time_boot_s - 0.5) < 1e-9


def test_clear_hysteresis_and_one_alarm_at_a_time():
    al = PipelineAlarms(1, "airspeed", raise_after_s=0.0, clear_after_s=1.0)
    pattern = [True] * 5 + [False] * 5 + [True] * 3 + [False] * 12
    ev = run(al, pattern)
    # the 0.5 s dip does not clear; only the final 1.2 s of H0 does
    assert [e.state for e in ev] == ["raised", "cleared"]
    assert ev[1].time_boot_s >= 1.3 + 1.0 - 1e-9
    assert ev[1].estimate == ev[0].estimate


def test_latched_alarm_never_clears():
    al = PipelineAlarms(1, "airspeed", latch=True, clear_after_s=0.1)
    ev = run(al, [True] * 2 + [False] * 50)
    assert [e.state for e in ev] == ["raised"]


def test_not_started_is_not_stale():
    al = PipelineAlarms(1, "airspeed", raise_after_s=0.3)
    # stale from the first step (inputs not all there yet): no event, no alarm
    assert run(al, [True] * 10, stale_at=set(range(0, 10))) == []


def test_stale_inputs_block_raising_and_emit_info_once():
    al = PipelineAlarms(1, "airspeed", raise_after_s=0.3)
    ev = run(al, [False] + [True] * 10, stale_at=set(range(1, 11)))
    assert [(e.fault, e.state, e.severity) for e in ev] == [("inputs_stale", "raised", "info")]
    # fresh again: info cleared, then the fault needs its full raise time from scratch
    ev = []
    for i in range(11, 21):
        ev += al.update(v(True), False, "", i * 0.1, i * 0.1)
    assert [(e.fault, e.state) for e in ev] == [("inputs_stale", "cleared"), ("airspeed_sensor", "raised")]
    assert ev[1].time_boot_s >= 1.1 + 0.3 - 1e-9
