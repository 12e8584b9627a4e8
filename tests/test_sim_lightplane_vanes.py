"""The light-aircraft simulator's sideslip and air-data vanes (``lightplane_vanes``, issue 17)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from groundfdi.sim import lightplane as lp
from groundfdi.sim.lightplane_vanes import AIRFRAME_VANES, vane_angles


def _run(turbulence: str, vanes: bool = True, faults: tuple[lp.Fault, ...] = (),
         duration_s: float = 60.0) -> lp.FlightRecord:
    fl = lp.Flight(airframe="trainer750", seed=3, duration_s=duration_s, wind_speed=6.0, turbulence=turbulence,
                   faults=faults, vanes=vanes, telemetry_hz=50)
    return lp.run(fl)


@pytest.fixture(scope="module")
def light():
    return _run("light")


def test_without_vanes_no_sideslip_and_no_aoa_ssa():
    rec = _run("light", vanes=False, duration_s=30.0)
    assert rec.streams["aoa_ssa"]["t"].size == 0
    assert not np.any(rec.truth["sideslip"])


def test_gusts_give_sideslip_that_the_aircraft_turns_into(light):
    calm = _run("none")
    air_c, air_l = calm.truth["on_ground"] == 0, light.truth["on_ground"] == 0
    b_calm = np.degrees(calm.truth["sideslip"][air_c])
    b_light = np.degrees(light.truth["sideslip"][air_l])
    assert np.abs(b_calm).max() < 0.5  # calm: only the adverse yaw of roll entries
    assert b_light.std() > 2.0 * max(b_calm.std(), 0.05)
    assert np.abs(b_light).max() < 5.0  # weathercocking keeps it small


def test_the_side_force_shows_in_the_imu():
    """A_y = q S C_Y,beta beta / m: the regression slope of the IMU's A_y on it is 1 (moderate
    turbulence for a wide spread of beta; 0.25 m/s^2 of vibration noise gives a standard error
    of about 0.15 on the slope, so 0.5-1.5 is a margin of three of them)."""
    rec = _run("moderate")
    tr, air = rec.truth, rec.truth["on_ground"] == 0
    af = rec.airframe
    side = 0.5 * tr["rho"] * tr["tas"] ** 2 * af.wing_area * AIRFRAME_VANES["trainer750"].c_y_beta / af.mass
    x = side[air] * tr["sideslip"][air]
    slope, _ = np.linalg.lstsq(np.column_stack([x, np.ones_like(x)]), rec.streams["highres_imu"]["ay"][air],
                               rcond=None)[0]
    assert 0.5 < slope < 1.5


def test_vanes_read_the_local_flow_at_the_boom(light):
    """Vane reading - (alpha, beta at the vane from position error and wash) is the vane's lag,
    noise and resolution only: within 0.5 deg rms; without the roll-rate term it is worse in turns."""
    vs = AIRFRAME_VANES["trainer750"]
    tr, s = light.truth, light.streams
    air = tr["on_ground"] == 0
    att = s["attitude"]
    ref = np.array([vane_angles(vs, a, b, p, q, r, v) for a, b, p, q, r, v in
                    zip(tr["alpha"], tr["sideslip"], att["p"], att["q"], att["r"], tr["tas"], strict=True)])
    err_a = s["aoa_ssa"]["aoa"] - ref[:, 0]
    err_b = s["aoa_ssa"]["ssa"] - ref[:, 1]
    assert math.degrees(np.sqrt(np.mean(err_a[air] ** 2))) < 0.5
    assert math.degrees(np.sqrt(np.mean(err_b[air] ** 2))) < 0.5


def test_vane_faults_add_to_the_reading_only():
    bias = lp.Fault("aoa_bias", 30.0, math.radians(2.0), t_end=40.0)
    osc = lp.Fault("ssa_osc", 45.0, math.radians(1.0), tau=2.0)
    clean, faulty = _run("very_light"), _run("very_light", faults=(bias, osc))
    t = clean.streams["aoa_ssa"]["t"]
    da = faulty.streams["aoa_ssa"]["aoa"] - clean.streams["aoa_ssa"]["aoa"]
    db = faulty.streams["aoa_ssa"]["ssa"] - clean.streams["aoa_ssa"]["ssa"]
    step = AIRFRAME_VANES["trainer750"].resolution
    on = (t >= 30.0) & (t < 40.0)
    assert np.allclose(da[on], math.radians(2.0), atol=step) and np.allclose(da[~on], 0.0, atol=step)
    want = np.where(t >= 45.0, math.radians(1.0) * np.sin(2 * math.pi * (t - 45.0) / 2.0), 0.0)
    assert np.allclose(db, want, atol=step)
    # the airspeed and the flight are untouched (the autopilot does not fly on the vanes)
    assert np.array_equal(faulty.streams["vfr_hud"]["airspeed"], clean.streams["vfr_hud"]["airspeed"])
    tf = dataclasses.asdict(bias.truth(1))
    assert (tf["pipeline"], tf["fault"], tf["kind"], tf["sensor"]) == ("airdata", "aoa_sensor", "bias", "aoa")
    assert osc.truth(1).kind == "oscillatory" and osc.truth(1).fault == "sideslip_sensor"
