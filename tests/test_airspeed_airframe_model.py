"""What the airspeed pipeline needs to know of an airframe it was not built on (issue 11, false alarms):
a governed constant-speed propeller turns the thrust-model residuals off, and the two-parameter drag
(28) takes its angle of attack from the flight path and a calibrated alpha term as an input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundfdi.atmosphere import G0
from groundfdi.calibrate.airspeed_fits import _two_parameter_fit
from groundfdi.calibrate.driver import signal_stream
from groundfdi.calibrate.propeller import GOVERNED_SLOPE, propeller_check, shaft_speed_response
from groundfdi.methods.synthetic_angles import flight_path_alpha
from groundfdi.methods.thrust_observer import ThrustModel, ThrustObserver
from groundfdi.pipelines.airspeed import AirspeedParams
from groundfdi.pipelines.airspeed.checks import LevelState, decide
from groundfdi.pipelines.airspeed.isolation import INCONSISTENT, Signatures, isolate
from groundfdi.sim import lightplane as lp

P = AirspeedParams()
GAM = (10.0, 10.0, 10.0)


def test_alpha_from_the_flight_path():
    """Level and climbing wings level: alpha = theta - gamma exactly; in a 20 deg bank the exact
    inversion (methods.synthetic_angles; checked against rotations in test_synthetic_angles) and
    the small-angle form (theta - gamma) / cos(phi) agree to within 0.1 deg at this climb."""
    v = 30.0
    gamma = math.asin(3.0 / v)  # climbing at 3 m/s
    assert float(flight_path_alpha(0.05, 0.0, 0.0, 0.0, v)) == pytest.approx(0.05, abs=1e-12)
    assert float(flight_path_alpha(gamma + 0.12, 0.0, 0.0, -3.0, v)) == pytest.approx(0.12, abs=1e-12)
    phi = math.radians(20.0)
    assert float(flight_path_alpha(gamma + 0.12 * math.cos(phi), phi, 0.0, -3.0, v)) == pytest.approx(
        0.12, abs=math.radians(0.1))


def test_calibrated_alpha_term_is_an_input_and_is_not_adapted():
    """With ``alpha_input`` the (28) term F_1(v_pitot) Theta_uua alpha moves the observer exactly as a
    change of the gravity term would, and Theta_uua stays at its calibrated value."""
    model = ThrustModel(mass=750.0, wing_area=14.9, prop_diameter=1.75, k_t0=0.1, k_t1=-0.08)
    a = ThrustObserver(model, gain=0.3, adaptation_gain=2e-5, theta_uu=-0.04, theta_uua=1.1, two_parameter=True)
    a.alpha_input = True
    a.theta_uuaa = 3.0  # C_x's alpha^2 coefficient
    b = ThrustObserver(model, gain=0.3, adaptation_gain=2e-5, theta_uu=-0.04)
    a.initialise(30.0)
    b.initialise(30.0)
    n, rho, pitch, alpha, dt = 40.0, 1.15, 0.2, 0.15, 0.04
    rng = np.random.default_rng(1)
    for _ in range(500):
        v = 28.0 + 0.3 * rng.standard_normal()
        f1 = model.f1(v, rho)
        pitch_b = math.asin(math.sin(pitch) - f1 * (1.1 + 3.0 * alpha) * alpha / G0)  # as a gravity change
        assert a.step(v, n, pitch, rho, dt, alpha) == pytest.approx(b.step(v, n, pitch_b, rho, dt), abs=1e-9)
    assert a.theta_uua == 1.1
    assert a.theta_uu == pytest.approx(b.theta_uu, abs=1e-12) and a.theta_uu != -0.04  # Theta_uu adapts


def _level(z, level, imu=True) -> LevelState:
    return LevelState(z, list(level), [1.0] * 4, False, False, imu)


def test_without_a_thrust_model_r2_r5_decide_and_freeze_nothing():
    """R2 and R5 far past their thresholds (a governor moving thrust at constant rpm): with the thrust
    model they decide and freeze; with a constant-speed propeller neither."""
    lv = _level((0.0, 3.0, 3.0, 3.0), (0.0, 3.0, 3.0, 0.3))
    with_model = decide(P, (0.0, 0.0, 0.0), GAM, lv, (False, True), True, True)
    assert with_model.d[1] and with_model.half
    without = decide(P, (0.0, 0.0, 0.0), GAM, lv, (False, True), True, True, thrust=False)
    assert not any(without.d) and not without.half and without.low and not without.r5
    assert without.guards == (False, False)


def _isolate_over(lv: LevelState, g, gps_state: int, thrust: bool, seconds: float) -> tuple[str | None, tuple]:
    since: dict[str, float] = {}
    sg = Signatures(0.3, 0.05, True, thrust)
    out = None
    for t in np.arange(0.0, seconds, 0.5):
        dec = decide(P, g, GAM, lv, (False, False), True, True, thrust)
        iso = isolate(P, dec, g, GAM, lv, sg, gps_state, since, float(t))
        since = iso.since
        if out is None and iso.diagnosis is not None:
            out = (iso.diagnosis, iso.candidates)
    return out or (None, ())


def test_without_a_thrust_model_r1_and_the_gps_check_decide():
    """A pitot fault in R1 alone: the pitot once GPS is consistent, "not yet isolated" (pitot or GPS)
    without the check; a thrust-model pattern (R2, R5 up, R1 quiet) is never called propulsion."""
    pitot = _level((2.0, 0.0, 2.0, 0.0), (2.0, 0.0, -2.0, 0.0))
    assert _isolate_over(pitot, (0.0, 0.0, 0.0), +1, False, P.isolation_hold_s + 1.0)[0] == "airspeed_sensor"
    diag, cand = _isolate_over(pitot, (0.0, 0.0, 0.0), 0, False, P.isolation_hold_s + 1.0)
    assert diag == INCONSISTENT and set(cand) == {"airspeed_sensor", "gps"}
    thrust_like = _level((0.0, 3.0, 3.0, 3.0), (0.0, 3.0, 3.0, 0.3))
    assert _isolate_over(thrust_like, (0.0, 50.0, 50.0), +1, False, 20.0)[0] is None
    assert _isolate_over(thrust_like, (0.0, 50.0, 50.0), +1, True, 20.0)[0] == "propulsion"


def _shaft_speed_slope(airframe: str, seed: int) -> float:
    rec = lp.run(lp.seeded_flight(airframe, seed, 420.0))
    v, r = rec.streams["vfr_hud"], rec.streams["rpm"]
    rpm = next(k for k in r if k != "t")
    st = signal_stream({"throttle": (v["t"], v["throttle"]), "groundspeed": (v["t"], v["groundspeed"]),
                        "engine_speed": (r["t"], r[rpm])})
    return shaft_speed_response(st, 0.8 * rec.airframe.v_stall)[0]


def test_calibrate_tells_a_governed_propeller_from_the_logs():
    """Tuning seeds: the tourer's governor holds the shaft speed (slope far below GOVERNED_SLOPE), the
    fixed-pitch trainer's follows the throttle (far above); a profile that says fixed pitch on the
    tourer's logs is corrected, a declared governor is kept."""
    governed, fixed = _shaft_speed_slope("tourer1030", 5003), _shaft_speed_slope("trainer750", 5003)
    assert governed < 0.5 * GOVERNED_SLOPE < 2.0 * GOVERNED_SLOPE < fixed
    assert propeller_check([governed], "fixed_pitch")[0] == "constant_speed"
    assert propeller_check([fixed], "fixed_pitch")[0] is None
    assert propeller_check([fixed], "constant_speed")[0] is None
    assert propeller_check([math.nan], "fixed_pitch") == (None, propeller_check([], "fixed_pitch")[1])


def test_two_parameter_drag_is_fitted_to_the_imu():
    """C_x = c0 + c1 alpha with gusty, heavy-tailed noise on two flights: both recovered."""
    rng = np.random.default_rng(7)
    runs, armed = [], []
    for _ in range(2):
        al = rng.uniform(-0.01, 0.25, 5000)
        cx = -0.04 + 0.9 * al + 0.01 * rng.standard_t(3, al.size)
        runs.append({"alpha": al, "cx_imu": cx})
        armed.append(np.ones(al.size, dtype=bool))
    def fit(**kw):
        return _two_parameter_fit(np.concatenate([r["cx_imu"][m] for r, m in zip(runs, armed, strict=True)]),
                                  np.concatenate([r["alpha"][m] for r, m in zip(runs, armed, strict=True)]), **kw)

    c0, c1, c2, line = fit(quadratic=False)
    assert c0 == pytest.approx(-0.04, abs=0.002) and c1 == pytest.approx(0.9, abs=0.02) and c2 == 0.0
    assert "two-parameter drag" in line
    # the climb's shape: the lift's forward component C_L sin(alpha) ~ C_L_alpha alpha^2
    for r in runs:
        r["cx_imu"] = r["cx_imu"] + 3.4 * r["alpha"] ** 2
    c0, c1, c2, _ = fit()
    assert c0 == pytest.approx(-0.04, abs=0.003) and c1 == pytest.approx(0.9, abs=0.06)
    assert c2 == pytest.approx(3.4, abs=0.25)
