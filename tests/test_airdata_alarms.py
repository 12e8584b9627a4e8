"""The ``airdata`` pipeline's alarms over a flight (issue 17): a standing fault stays raised while
its estimate says it is there and clears once it is gone."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from groundfdi.alarms import alarms_for
from groundfdi.profile import load_profile
from groundfdi.sim import airdata as sa

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from airdata_common import drive  # noqa: E402

#: thresholds calibrated on 30 min of the simulator's 0.3 m/s turbulence (docs/airdata.md,
#: "Fault-free turbulent hour"): the setting in which C_V of a flagged sensor wanders
TURBULENT_T = [1.65, 2.04e-4, 1.96e-4]


@pytest.fixture(scope="module")
def turbulent():
    prof = load_profile("citation")
    return prof, dataclasses.replace(prof.pipelines["airdata"], threshold=TURBULENT_T)


def _events(fl: sa.Flight, params, prof) -> list:
    run = drive(fl, params, prof)
    al = alarms_for(1, "airdata", params)
    out = []
    for k, vs in enumerate(run.verdicts):
        out += al.update(vs, False, "", float(run.t[k]), float(run.t[k]))
    return out


def _bias_flight(t_end: float | None) -> sa.Flight:
    # seed 7: in its gusts the V state drifts while V is flagged and C_V falls below T 4 s after
    # the onset (the paper's F_A = C > T alone then clears the alarm with the bias present)
    return sa.sample(dataclasses.replace(sa.long_flight_params(60.0, seed=7),
                                         faults=(sa._fault("airspeed", "bias", 30.0, t_end, 2.0),)))


def test_standing_bias_stays_raised_to_the_end(turbulent):
    prof, params = turbulent
    fl = _bias_flight(None)
    ev = _events(fl, params, prof)
    assert [(e.sensor, e.state) for e in ev] == [("airspeed", "raised")]
    assert 30.0 < ev[0].t < 31.0 and ev[0].estimate["kind"] == "bias"
    # the paper's flag alone (hold_z = 0) reports this standing bias cleared
    paper = _events(fl, dataclasses.replace(params, hold_z=0.0), prof)
    assert [(e.sensor, e.state) for e in paper][:2] == [("airspeed", "raised"), ("airspeed", "cleared")]
    assert paper[1].t < 60.0


def test_removed_bias_is_cleared_after_it_goes(turbulent):
    prof, params = turbulent
    ev = _events(_bias_flight(45.0), params, prof)
    assert [(e.sensor, e.state) for e in ev] == [("airspeed", "raised"), ("airspeed", "cleared")]
    # cleared after the bias went: the clear hysteresis (2 s) plus the estimate's window
    assert 45.0 + params.alarm.clear_s <= ev[1].t < 45.0 + params.alarm.clear_s + 2.0


def test_no_diagnosis_on_the_ground_and_a_new_initial_update_once_flying():
    """The take-off run (ground speed below the airframe's in-flight speed, 0.8 x stall_speed):
    no filter, no verdicts, even with a broken airspeed reading; flying: the initial update,
    then verdicts; back below it (landing): the filter is dropped."""
    from groundfdi.pipeline import pipeline_class
    from groundfdi.signals import SignalState

    prof = load_profile("citation")
    assert prof.airframe.in_flight_speed == pytest.approx(40.0)
    P = pipeline_class("airdata")(prof.pipelines["airdata"], prof)
    fl = sa.sample(sa.nominal_params(seed=23, duration_s=6.0))
    sigs = fl.signals()
    sig = SignalState()
    out: list[list] = []
    for k, tb in enumerate(fl.boot_s.tolist()):
        t = fl.t[k]
        sig.value["groundspeed"], sig.time["groundspeed"] = (20.0 if t < 2.0 or t > 5.0 else 85.0), tb
        for n in ("ax", "ay", "az", "gyro_x", "gyro_y", "gyro_z"):
            sig.value[n], sig.time[n] = float(sigs[n][k]), tb
        out.append(P.step(tb, sig))
        for n in ("airspeed", "aoa", "ssa", "roll", "pitch", "yaw"):
            sig.value[n], sig.time[n] = float(sigs[n][k]) + (30.0 if n == "airspeed" and t < 2.0 else 0.0), tb
        if k == int(1.9 / 0.01):
            assert P.filter is None and P.series["mode"] == 0.0
    t = fl.t
    assert all(out[k] == [] for k in np.flatnonzero(t < 2.0))
    flying = np.flatnonzero((t > 3.0) & (t < 5.0))
    assert all(len(out[k]) == 3 and not any(v.active for v in out[k]) for k in flying)
    assert P.filter is None and out[-1] == []
