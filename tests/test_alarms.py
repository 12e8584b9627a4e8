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


def test_latched_alarm_never_clears_without_an_acknowledgement():
    al = PipelineAlarms(1, "airspeed", latch=True, clear_after_s=0.1)
    ev = run(al, [True] * 2 + [False] * 50)
    assert [(e.fault, e.state) for e in ev] == [("airspeed_sensor", "raised"), ("condition_cleared", "raised")]
    assert ev[1].severity == "info" and ev[1].evidence["alarm"] == "airspeed_sensor"
    assert al.active()  # still raised


def test_latched_critical_clears_when_cleared_and_acknowledged_whichever_last():
    # the condition clears first: the alarm waits for the operator, then clears at the acknowledgement
    al = PipelineAlarms(1, "airspeed", clear_after_s=0.2, latch_critical=True)
    ev = run(al, [True] * 3 + [False] * 10)
    assert [e.fault for e in ev] == ["airspeed_sensor", "condition_cleared"]
    ev = al.acknowledge("airspeed_sensor", "airspeed", 5.0, 5.0)
    assert [(e.fault, e.state, e.severity) for e in ev] == [("airspeed_sensor", "cleared", "critical")]
    assert ev[0].time_boot_s == 5.0 and not al.active()
    # acknowledged while active: nothing clears then; it clears with its condition
    al = PipelineAlarms(1, "airspeed", clear_after_s=0.2, latch_critical=True)
    run(al, [True] * 3)
    assert al.acknowledge("airspeed_sensor", "airspeed", 0.3, 0.3) == []
    ev = []
    for i in range(3, 10):
        ev += al.update(v(False), False, "", i * 0.1, i * 0.1)
    assert [(e.fault, e.state) for e in ev] == [("airspeed_sensor", "cleared")]
    # a warning does not latch; without latch_critical (replay) a critical one clears on its own
    warn = PipelineAlarms(1, "airspeed", clear_after_s=0.2, latch_critical=True)
    wv = [Verdict("airspeed_sensor", "airspeed", True, "warning", "w")]
    evw = warn.update(wv, False, "", 0.0, 0.0) + warn.update([Verdict("airspeed_sensor", "airspeed", False)],
                                                           False, "", 1.0, 1.0)
    evw += warn.update([Verdict("airspeed_sensor", "airspeed", False)], False, "", 2.0, 2.0)
    assert [e.state for e in evw] == ["raised", "cleared"]
    assert [e.state for e in run(PipelineAlarms(1, "airspeed", clear_after_s=0.2), [True] * 3 + [False] * 5)] \
        == ["raised", "cleared"]


def test_a_latched_condition_that_returns_is_raised_again_unacknowledged():
    al = PipelineAlarms(1, "airspeed", clear_after_s=0.2, latch_critical=True)
    ev = run(al, [True] * 3 + [False] * 5 + [True] * 2)
    assert [(e.fault, e.state) for e in ev] == [("airspeed_sensor", "raised"), ("condition_cleared", "raised"),
                                                ("airspeed_sensor", "raised")]
    assert al.acknowledge("airspeed_sensor", "airspeed", 2.0, 2.0) == []  # active again: nothing clears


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


def test_the_console_line_of_a_latched_alarm_names_the_alarm() -> None:
    from io import StringIO

    from rich.console import Console

    from groundfdi.sinks import ConsoleSink

    con = Console(file=StringIO(), width=200)
    sink = ConsoleSink(con)
    al = PipelineAlarms(2, "airdata", clear_after_s=0.2, latch_critical=True)
    for e in run(al, [True] * 3 + [False] * 5):
        sink(e)
    lines = con.file.getvalue().splitlines()
    assert lines[0].startswith("RAISED ") and "airdata/airspeed_sensor" in lines[0]
    assert lines[1].startswith("LATCHED") and "airdata/airspeed_sensor airspeed: condition cleared: acknowledge" \
        in lines[1]
