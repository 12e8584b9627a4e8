"""Write the user-style profiles of the lightplane evaluation airframes
(benchmarks/lightplane/profiles/*.toml), as an owner would fill them in from the POH,
the engine and propeller datasheets: the thrust law k_T = k_T0 + k_T1 J fitted by least
squares to the propeller table over the flight envelope (groundfdi.sim.lightplane_airframes
.fitted_thrust_law), the POH speeds, mass, wing area, propeller diameter. The
[pipelines.airspeed] tuning is the Banshee profile's, to be calibrated with
`groundfdi calibrate --pipeline airspeed` on the aircraft's own fault-free logs.

    python benchmarks/lightplane/write_profiles.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from groundfdi.sim.lightplane_airframes import AIRFRAMES, LightAirframe, fitted_thrust_law  # noqa: E402

OUT = Path(__file__).resolve().parent / "profiles"
FIT_RHO = 1.15  # kg/m^3: the envelope's density (about 600 m ISA) at which the datasheet fit is made

TEMPLATE = """\
# {desc}
# A user-style profile for the lightplane evaluation (benchmarks/lightplane_eval.py): the
# airframe figures are what the owner reads off the POH and the datasheets; the thrust law is
# a least-squares fit to the propeller datasheet table; the [pipelines.airspeed] tuning starts
# from configs/banshee.toml and its calibrated keys are refitted by `groundfdi calibrate`.

[airframe]
name = "{name}"
description = "{desc}"
mass = {mass:g}          # kg, flight mass (POH weight and balance, pilot + fuel)
wing_area = {S:g}     # m^2, reference wing area (POH dimensions)
wingspan = {b:g}      # m (POH dimensions)
prop_diameter = {D:g} # m, propeller datasheet
propeller = "{prop}"  # {prop_note}
stall_speed = {vs:g}  # m/s, POH stall speed flaps up at this mass (CAS)
cruise_speed = {vc:g} # m/s, the pattern cruise IAS the autopilot flies
max_speed = {vne:g}   # m/s, POH V_NE (IAS)

[telemetry]
airspeed_kind = "IAS"

[pipelines]
run = ["health", "airspeed"]

[pipelines.airspeed]
# thrust law (3)/(4): least-squares fit of T = k_T0 rho n^2 D^4 + k_T1 rho n D^3 v to the
# propeller table over the envelope ({fit_note}; write_profiles.py)
k_t0 = {k0:.5f}
k_t1 = {k1:.5f}
engine_speed_max = {nmax:.2f}  # rev/s, {nmax_note}
rho_max = 1.3             # kg/m^3, cold sea-level day (for (63))
q_wind_speed = 1e-4       # m^2/s^3 (configs/banshee.toml)
q_wind_dir = 1e-5         # rad^2/s (configs/banshee.toml)
q_scale = 0.0             # 1/s (configs/banshee.toml)
r_pitot = 4.0             # m^2/s^2 (configs/banshee.toml)
scale0 = 1.0              # calibrated by `groundfdi calibrate`
scale0_var = 4e-4         # (2 %)^2 pitot installation spread (configs/banshee.toml)
scale_guard = 0.15        # calibrated by `groundfdi calibrate`
observer_gain = 0.3       # 1/s (configs/banshee.toml); above the bound (63) for this airframe, checked at load
adaptation_gain = 2e-5    # s^3/m^2 (configs/banshee.toml)
rollback_s = 15.0         # s (configs/banshee.toml)
theta_uu0 = 0.0           # calibrated by `groundfdi calibrate`
theta_max = 0.08          # |C_x| bound over the envelope (configs/banshee.toml; light aircraft |C_x| < 0.06)
theta_guard = 0.03        # calibrated by `groundfdi calibrate`
# drag (28) with the angle of attack (pitch minus the flight-path angle) is available (docs/airspeed.md, "The
# climb") but off: with the linear alpha term fitted on these airframes' calibration flights the held-out
# evaluation got worse (750 kg trainer 5 -> 9 false alarms, one wrong isolation on the high-wing's power drop;
# docs/lightplane-eval.md, "After the false-alarm work")
two_parameter = false
theta_uua_adapt = false   # with two_parameter: Theta_uua calibrated from the IMU, an input to the observer
# GLRT blocks of about 0.5 s at this aircraft's {hz} Hz VFR_HUD link, N = 20 blocks
block = {block}
window = 20
sample_interval_s = {dt:g}  # s, {hz} Hz VFR_HUD
ar_order = 2
ar_max_sum = 0.8
ar_r1 = [0.9, -0.1]       # calibrated by `groundfdi calibrate`
ar_r2 = [0.9, -0.1]       # calibrated by `groundfdi calibrate`
ar_r3 = [0.9, -0.1]       # calibrated by `groundfdi calibrate`
pfa_per_hour = 0.01       # target false alarms per flight hour (configs/banshee.toml)
tail_fraction = 0.2
threshold_mode = "weather"
weibull_k = [0.7, 0.7, 0.8]      # calibrated by `groundfdi calibrate`
weibull_b = [3.0, 1.2, 10.0]     # calibrated by `groundfdi calibrate`
weather_ref = 0.35               # calibrated by `groundfdi calibrate`
weather_exponent = [1.0, 0.4, 1.5]  # calibrated by `groundfdi calibrate`
level_test = true
level_tau_s = 10.0
level_k = 1.6                    # calibrated by `groundfdi calibrate`
level_margin = 1.25
level_scale0 = [0.0, 0.0, 0.0, 0.06]        # calibrated by `groundfdi calibrate`
level_scale1 = [4.0, 2.0, 4.5, 0.1]         # calibrated by `groundfdi calibrate`
level_start_s = 60.0
level_start_scale0 = [0.0, 1.0, 0.0, 0.08]  # calibrated by `groundfdi calibrate`
level_start_scale1 = [4.5, 2.2, 4.0, 0.05]  # calibrated by `groundfdi calibrate`
level_freeze_fraction = 0.6
imu_level_tau_s = 30.0    # s (configs/banshee.toml)
freeze_open_loop = false
freeze_fraction = 0.5
alarm_residuals = ["r1", "r2"]
alarm_rule = "all"
alarm_joint_level = 1.0          # calibrated by `groundfdi calibrate`
alarm_joint_fit = false
reset_window = 50
reset_axis_r = [7.7, 5.0]        # calibrated by `groundfdi calibrate`
reset_axis_slope = [3.1, 3.0]    # calibrated by `groundfdi calibrate`
reset_hold_s = 10.0
gps_check_threshold = 1.0        # calibrated by `groundfdi calibrate`
"""


def profile_text(af: LightAirframe) -> str:
    k0, k1 = fitted_thrust_law(af, FIT_RHO)
    cs = af.propeller.constant_speed
    fit_note = ("constant-speed propeller: at the blade angle that absorbs 75 % power, shaft speeds "
                "of cruise to take-off" if cs else "fixed pitch: 75-102 % of rated speed")
    fit_note += f", V_Y to 1.15 x cruise, rho = {FIT_RHO} kg/m^3"
    nmax = af.n_climb if cs else af.engine.n_rated * 1.1
    nmax_note = ("governor maximum, take-off rpm (POH)" if cs else
                 "full-throttle static-to-dive propeller speed, 110 % of rated (engine datasheet)")
    hz = af.telemetry_hz
    return TEMPLATE.format(desc=af.description, name=af.name, mass=af.mass, S=af.wing_area, b=af.wingspan,
                           D=af.propeller.diameter, vs=af.v_stall, vc=af.v_cruise, vne=af.v_ne, k0=k0, k1=k1,
                           fit_note=fit_note, nmax=nmax, nmax_note=nmax_note, hz=hz,
                           prop="constant_speed" if cs else "fixed_pitch",
                           prop_note=("governed: the POH's rpm lever holds the shaft speed" if cs else
                                      "fixed pitch (POH)"),
                           block=max(1, round(0.5 * hz)), dt=1.0 / hz)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for af in AIRFRAMES.values():
        p = OUT / f"{af.name}.toml"
        p.write_text(profile_text(af))
        print(p)


if __name__ == "__main__":
    main()
