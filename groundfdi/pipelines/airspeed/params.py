"""Parameters of the ``airspeed`` pipeline: the profile table ``[pipelines.airspeed]``.

The fields come in the groups the pipeline's parts read (propulsion model, wind EKF, thrust
observer, parameter guards, GLRT and thresholds, level test, IMU residual R5, GPS check,
adaptation halt, isolation, reset to normal, arming and staleness, alarm manager), in that
order in ``docs/profile-reference.md``; the profile keys themselves are flat. Below the table:
the named constants of the step, each with its reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from ...alarms import AlarmPolicy
from ...methods.thrust_observer import ThrustModel
from ...schema import param

HB = "Hansen & Blanke"
RESIDUALS = ("r1", "r2", "r3")


@dataclass
class AirspeedParams:
    """Wind EKF, adaptive thrust observer, GLRTs, thresholds and reset test of the
    ``airspeed`` pipeline (Hansen & Blanke). Calibrated values come from
    ``groundfdi calibrate --pipeline airspeed``."""

    # --- propulsion model (3)/(4)
    k_t0: float = param(0.17, doc="thrust coefficient k_T0 of k_T = k_T0 + k_T1 J (4)",
                        source=f"{HB} Fig. 2, NACA two-blade propeller")
    k_t1: float = param(-0.125, doc="thrust coefficient slope k_T1 of (4) (negative)",
                        source=f"{HB} Fig. 2")
    engine_speed_max: float = param(125.0, doc="n_max of the gain bound (63)", units="rev/s", lo=1.0)
    rho_max: float = param(1.3, doc="largest air density of the envelope, for (63)", units="kg/m^3", lo=0.1)
    # --- wind EKF (5)-(16)
    q_wind_speed: float = param(1e-4, doc="random-walk intensity of the wind speed v_w", units="m^2/s^3", lo=0.0)
    q_wind_dir: float = param(1e-5, doc="random-walk intensity of the wind direction psi_w", units="rad^2/s",
                              lo=0.0)
    q_scale: float = param(0.0, doc="random-walk intensity of the pitot scale a", units="1/s", lo=0.0)
    r_pitot: float = param(4.0, doc="pitot measurement noise variance R", units="m^2/s^2", lo=1e-6)
    scale0: float = param(1.0, doc="calibrated pitot scale a (6) the EKF starts from", lo=0.3, hi=2.0)
    scale0_var: float = param(1e-6, doc="initial variance of a (small: a is calibrated, and a free a "
                                "trades against the wind in gusts)", lo=0.0)
    wind_speed0_var: float = param(25.0, doc="initial variance of v_w (starts at 0)", units="m^2/s^2", lo=0.0)
    wind_dir0_var: float = param(4.0, doc="initial variance of psi_w", units="rad^2", lo=0.0)
    innovation_clip: float = param(2.5, doc="the EKF corrects with the innovation clipped at this many "
                                   "standard deviations (robust to gusts)", lo=0.1)
    scale_bound: float = param(0.25, doc="a_hat is projected onto scale0 +- this", lo=0.0)
    # --- thrust observer (36)
    observer_gain: float = param(0.3, doc="observer gain L of (36); checked against the bound (63)",
                                 units="1/s", lo=0.0)
    adaptation_gain: float = param(2e-5, doc="gain k of the parameter update (33) (the paper: 1, units dropped)",
                                   units="s^3/m^2", lo=0.0)
    theta_uu0: float = param(0.0, doc="calibrated Theta_uu (29) the observer starts from", lo=-1.0, hi=1.0)
    theta_uua0: float = param(0.0, doc="calibrated Theta_uua (28), two-parameter form only", lo=-10.0, hi=10.0)
    theta_uuaa0: float = param(0.0, doc="calibrated coefficient of alpha^2 in C_x, with theta_uua_adapt false only: "
                               "C_x = C_L sin(alpha) - C_D cos(alpha) ~ c0 + c1 alpha + c2 alpha^2 with C_L linear in "
                               "alpha (the climb at high alpha)", lo=-50.0, hi=50.0)
    theta_max: float = param(0.08, doc="projection bound |Theta| <= theta_max (Appendix B)", lo=1e-4)
    two_parameter: bool = param(False, doc="use F_Ax of (28) with the angle of attack: the aoa signal when it is "
                                "fresh, else the pitch minus the flight-path angle from the GPS vertical speed")
    theta_uua_adapt: bool = param(True, doc="two-parameter form: adapt Theta_uua (33) (the paper); false: "
                                  "Theta_uua is the calibrated theta_uua0 and its term F_1 Theta_uua alpha is "
                                  "evaluated at the pitot airspeed, an input outside the gain bound (63)")
    freeze_open_loop: bool = param(False, doc="frozen thrust observer runs open loop (paper, Sec. VIII); "
                                   "false: only its parameters freeze and the gain term stays, so R2 keeps "
                                   "lambda/(L + lambda) of a pitot bias without the open-loop model drift")
    # --- parameter guards (checks.ParameterGuard; not in the paper)
    scale_guard: float = param(0.05, doc="|a_hat - scale0| beyond this counts as R1 evidence (leak guard)",
                               lo=0.0)
    theta_guard: float = param(0.03, doc="|Theta_uu - theta_uu0| beyond this counts as R2 evidence", lo=0.0)
    guard_margin: float = param(1.25, doc="calibrate sets scale_guard and theta_guard to this times the largest "
                                "fault-free deviation of a_hat and Theta_uu from their calibrated values", lo=1.0)
    # --- GLRT (39)-(42) and its thresholds (43)-(44) (checks.GlrtCheck)
    block: int = param(12, doc="residual samples averaged into one GLRT sample (decimation: the residuals "
                       "are coloured by gusts at the telemetry rate)", units="samples", lo=1, hi=1000)
    window: int = param(20, doc="GLRT window N", units="blocks", lo=4, hi=1000)
    glrt_iterations: int = param(1, doc="warm-started scoring steps per sample", lo=1, hi=10)
    sample_interval_s: float = param(0.04, doc="nominal airspeed sample interval (per-hour rates)", units="s",
                                     lo=1e-3)
    ar_order: int = param(2, doc="order p of the AR pre-whitening filters fitted by calibrate (0 = none)", lo=0,
                          hi=10)
    ar_max_sum: float = param(0.8, doc="calibrate shrinks AR coefficients so their sum stays below this "
                              "(a near-unit root would whiten a bias away)", lo=0.0, hi=1.0)
    ar_r1: list[float] = param([0.0], doc="AR pre-whitening coefficients of R1 (Yule-Walker, fault-free)")
    ar_r2: list[float] = param([0.0], doc="AR pre-whitening coefficients of R2")
    ar_r3: list[float] = param([0.0], doc="AR pre-whitening coefficients of R3")
    pfa_per_hour: float = param(0.01, doc="target false alarms per flight hour per residual", units="1/h",
                                lo=1e-9)
    tail_fraction: float = param(0.2, doc="calibrate fits the Weibull to this upper tail of the statistic",
                                 lo=1e-3, hi=1.0)
    threshold_mode: Literal["fixed", "weather"] = param(
        "weather", doc="fixed (44) or weather-following (scaled by the turbulence index)")
    weibull_k: list[float] = param([0.8, 0.8, 0.8], doc="Weibull shape k_w of the R1, R2, R3 GLRT (43)")
    weibull_b: list[float] = param([3.0, 3.0, 3.0], doc="Weibull design scale b_w of R1, R2, R3 (43)")
    weather_ref: float = param(0.3, doc="reference turbulence index s_ref of the weather law", units="m/s^2",
                               lo=1e-6)
    weather_exponent: list[float] = param([0.0, 0.0, 0.0], doc="weather-law exponents kappa of R1, R2, R3")
    weather_ratio_lo: float = param(0.5, doc="lower clip of s/s_ref", lo=0.0)
    weather_ratio_hi: float = param(4.0, doc="upper clip of s/s_ref", lo=1.0)
    weather_tau_s: float = param(60.0, doc="averaging time of the turbulence index", units="s", lo=1.0)
    weather_mean_tau_s: float = param(2.0, doc="high-pass time constant of the turbulence index: RMS of "
                                      "az + g cos(theta)/cos(phi) about its running mean", units="s", lo=0.05)
    # --- level test beside the GLRT (checks.LevelCheck, methods/level_test.py; not in the paper)
    level_test: bool = param(True, doc="run the level (mean-shift) test on R1, R2, R3 beside the GLRT: H1 when "
                             "the EMA of a residual leaves level_k m(s), m(s) = scale0 + scale1 s, s the "
                             "turbulence index")
    level_tau_s: float = param(10.0, doc="time constant of the residual levels (EMA)", units="s", lo=0.1)
    level_k: float = param(1.5, doc="level threshold as a multiple of the fault-free scale m(s) (calibrate: "
                           "Gumbel extrapolation of the per-flight maxima to pfa_per_hour, at least level_margin)",
                           lo=0.1)
    level_margin: float = param(1.25, doc="calibrate: level_k is at least this (x the envelope of the largest "
                                "calibration levels)", lo=1.0)
    level_scale0: list[float] = param([1.0, 0.5, 1.0, 0.2], doc="fault-free scale of the R1, R2, R3, R5 levels: the "
                                      "envelope of the per-flight largest |level| in calm air (calibrated)",
                                      units="m/s")
    level_scale1: list[float] = param([3.0, 1.0, 3.0, 0.2], doc="growth of that envelope with the turbulence index "
                                      "(calibrated)", units="s")
    level_start_s: float = param(60.0, doc="the first this-many seconds after a residual is armed (the "
                                 "observer's parameters and the wind still settling) use the start envelope",
                                 units="s", lo=0.0)
    level_start_scale0: list[float] = param([2.0, 1.0, 2.0, 0.3], doc="as level_scale0 over the start window "
                                            "(calibrated)", units="m/s")
    level_start_scale1: list[float] = param([3.0, 1.0, 3.0, 0.3], doc="as level_scale1 over the start window "
                                            "(calibrated)", units="s")
    level_freeze_fraction: float = param(0.6, doc="freeze both estimators when a level passes this fraction of "
                                         "its threshold (as freeze_fraction for the GLRT)", lo=0.0, hi=1.0)
    # --- IMU residual R5 (residuals.py; not in the paper)
    imu_residual: bool = param(True, doc="R5 = body-x specific force (IMU ax) minus the thrust model's at the pitot "
                               "airspeed: a level-tested residual that gusts hardly reach; it stands beside R2 "
                               "(pitot alarm R1 + R2 or R5, propulsion R2 or R5 with R1 quiet)")
    imu_offset_tau_s: float = param(120.0, doc="R5 is taken about its own running mean over this time (the "
                                    "accelerometer bias and the airframe's drag offset), updated only while the "
                                    "estimators adapt (a cumulative mean until this much flight)", units="s", lo=1.0)
    imu_level_tau_s: float = param(10.0, doc="time constant of R5's level (the others use level_tau_s)",
                                   units="s", lo=0.1)
    imu_max_age_s: float = param(0.5, doc="ax older than this: R5 is not updated", units="s", lo=0.01)
    # --- GPS position check (checks.GpsCheck; not in the paper)
    gps_check: bool = param(True, doc="check GPS velocity against GPS position (lat/lon of the same source) over "
                            "gps_check_window_s; a velocity inconsistent with the position is the GPS "
                            "signature, a consistent one rules GPS out (methods/gps_consistency.py)")
    gps_check_window_s: float = param(10.0, doc="window of the GPS consistency check", units="s", lo=1.0)
    gps_check_threshold: float = param(1.5, doc="GPS velocity inconsistent beyond this (calibrate: 1.5 x the "
                                       "largest fault-free value, at least 0.5); below half of it GPS is "
                                       "consistent", units="m/s", lo=0.05)
    # --- pitot response to the aircraft's own accelerations (response.py, methods/pitot_response.py; not in
    # the paper): a frozen reading or a pneumatic lag
    response_check: bool = param(True, doc="compare the pitot with the integrated air-path acceleration the IMU "
                                 "sees over response_window bins: the GLR g = N/2 ln(S(0) / min_tau S(tau)) of a "
                                 "lagging (tau in response_taus) or frozen (tau = inf) pitot against one that follows; "
                                 "above response_threshold it is the pitot's signature (propulsion and GPS do not "
                                 "move it)")
    response_bin_s: float = param(1.0, doc="the pitot and the inertial speed are averaged over bins of this length",
                                  units="s", lo=0.05, source="the pneumatic lags of interest are >= 5 s; 1 s bins "
                                  "average the pitot's white noise and the engine vibration on ax")
    response_window: int = param(30, doc="bins of the response test's window", units="bins", lo=4, hi=1000,
                                 source="tuning flights (seeds 5140-5147): 30 s separated frozen and tau = 20 s lags "
                                 "(g 77-194) from fault-free flights (g <= 26); 60 s only delayed them")
    response_taus: list[float] = param([5.0, 10.0, 20.0, 40.0], doc="the finite lags tried (the frozen reading, "
                                       "tau = inf, always is)", units="s")
    response_threshold: float = param(0.0, doc="g above this is the pitot's signature (calibrate: "
                                      "response_margin x the largest fault-free g; 0: not calibrated, off)", lo=0.0)
    response_margin: float = param(1.5, doc="calibrate: response_threshold is this x the largest fault-free g",
                                   lo=1.0, source="as the GPS check's 1.5 x the largest fault-free value")
    # --- pitot bias against the GPS wind triangle with the scale fixed (triangle.py, methods/triangle_bias.py;
    # not in the paper): a bias present from take-off, which the adaptive estimators learn
    triangle_check: bool = param(True, doc="estimate the pitot bias from the squared wind triangle with the scale "
                                 "fixed at scale0 and its constant free, over the flight; |b| - triangle_sigmas sd "
                                 "above triangle_threshold is the pitot's signature (a GPS velocity offset goes into "
                                 "the wind, a propulsion fault does not reach it)")
    triangle_corr_s: float = param(5.0, doc="the triangle's residual variance is inflated by this many seconds of "
                                   "samples (gusts correlate them)", units="s", lo=0.0,
                                   source="the light aircraft's turbulence length over airspeed, ~5 s "
                                   "(docs/sim-lightplane.md); tuning flights 5152-5155 and 5000-5003")
    triangle_sigmas: float = param(3.0, doc="the bias counts as |b| - this x its standard deviation", lo=0.0,
                                   source="a 3-sigma lower bound (set a priori)")
    triangle_threshold: float = param(0.0, doc="|b| - triangle_sigmas sd above this is the pitot's signature "
                                      "(calibrate: triangle_margin x the largest fault-free value, at least 0.5 m/s; "
                                      "0: not calibrated, off)", units="m/s", lo=0.0)
    triangle_margin: float = param(1.5, doc="calibrate: triangle_threshold is this x the largest fault-free value",
                                   lo=1.0, source="as the GPS check's 1.5 x the largest fault-free value")
    # --- adaptation halt, Sec. VIII (halt.py)
    freeze_fraction: float = param(0.5, doc="freeze both estimators when a GLRT passes this fraction of its "
                                   "threshold", source=f"{HB} Sec. VIII (gamma_i/2)", lo=0.0, hi=1.0)
    rollback_s: float = param(15.0, doc="on freezing, the estimators' parameters and wind go back to their values "
                              "this long ago (before the fault had been learnt)", units="s", lo=0.0)
    unfreeze_fraction: float = param(0.25, doc="adaptation resumes once every GLRT stays below this fraction "
                                     "of its threshold for unfreeze_hold_s (hysteresis)", lo=0.0, hi=1.0)
    unfreeze_hold_s: float = param(5.0, doc="see unfreeze_fraction", units="s", lo=0.0)
    freeze_timeout_s: float = param(60.0, doc="resume adaptation after this long frozen without a diagnosis",
                                    units="s", lo=1.0)
    # --- isolation, Table II (isolation.py)
    alarm_residuals: list[str] = param(["r1", "r2"], doc="residuals whose H1 raises the airspeed_sensor alarm")
    alarm_rule: Literal["all", "any"] = param("all", doc="all (paper) or any of alarm_residuals")
    alarm_joint_level: float = param(1.0, doc="with alarm_rule all: the airspeed_sensor alarm needs every "
                                     "alarm residual above this fraction of its own threshold (1 = each at "
                                     "its own gamma, the paper's rule); calibrate fits it to the Weibull tail "
                                     "of min_i g_i/gamma_i for the per-hour target, never above 1",
                                     lo=0.01, hi=1.0)
    alarm_joint_fit: bool = param(False, doc="calibrate writes its fitted alarm_joint_level (otherwise it only "
                                  "reports it and writes 1): off, the fitted level let one fault-free alarm "
                                  "through in 20 h of held-out flights (docs/airspeed.md)")
    isolation_hold_s: float = param(5.0, doc="a GPS or propulsion signature (and an unisolated detection) must "
                                    "hold this long", units="s", lo=0.0)
    isolation_sigma_fraction: float = param(
        0.5, doc="isolation by hypotheses: each residual level's noise standard deviation is this fraction of "
        "its current level threshold (the threshold ~ 2 sigma of the fault-free levels)",
        source="set a priori (the level thresholds are fitted envelopes of fault-free maxima, ~2 sigma); checked on "
        "replay_logs and the lightplane tuning flights, seeds 5000+ (docs/airspeed.md, isolation)", lo=1e-3)
    isolation_margin: float = param(
        3.0, doc="a hypothesis (pitot, propulsion, GPS) is decided only when its misfit is below every other's by "
        "this much (2 ln of the likelihood ratio: 3 = a ratio of e^1.5 ~ 4.5); otherwise the detection is "
        "airspeed_inconsistent, a warning", source="the largest margin that keeps the replay_logs delays "
        "(banshee_step decides at 2 ln LR = 3.04; 4 delayed it by 1 s)", lo=0.0)
    # --- reset to normal (47)-(48) (isolation.ResetToNormal)
    reset_window: int = param(50, doc="least-squares slope window of (47)", units="samples", lo=4)
    reset_axis_r: list[float] = param([1.5, 1.5], doc="ellipse half-axes R_t of R1, R2 (48)", units="m/s")
    reset_axis_slope: list[float] = param([1.0, 1.0], doc="ellipse half-axes Rdot_t of R1, R2 (48)",
                                          units="m/s^2")
    reset_hold_s: float = param(10.0, doc="normal must hold this long to clear a diagnosis", units="s", lo=0.0)
    # --- arming, staleness
    arm_delay_s: float = param(8.0, doc="in flight this long before decisions (the window fills meanwhile)",
                               units="s", lo=0.0)
    wind_init_sigma: float = param(0.7, doc="the EKF starts (and R1 is armed) once the least-squares wind "
                                   "triangle's wind is known to this 1-sigma", units="m/s", lo=0.01)
    wind_init_max_s: float = param(600.0, doc="give up waiting for the wind and start the EKF at the current "
                                   "least-squares wind after this long", units="s", lo=1.0)
    gps_max_age_s: float = param(1.5, doc="GPS older than this: inputs stale", units="s", lo=0.05)
    rpm_max_age_s: float = param(1.5, doc="engine speed older than this: inputs stale", units="s", lo=0.05)
    attitude_max_age_s: float = param(1.0, doc="attitude older than this: inputs stale", units="s", lo=0.05)
    max_gap_s: float = param(1.0, doc="airspeed gap after which the GLRT windows restart", units="s", lo=0.05)
    # --- alarm manager
    alarm: AlarmPolicy = param(AlarmPolicy(raise_s=0.0, clear_s=2.0), doc="alarm policy")

    def validate(self) -> None:
        for name in ("weibull_k", "weibull_b", "weather_exponent"):
            v = getattr(self, name)
            if len(v) != 3:
                raise ValueError(f"{name} to have 3 values (R1, R2, R3), got {len(v)}")
        for name in ("level_scale0", "level_scale1", "level_start_scale0", "level_start_scale1"):
            v = getattr(self, name)
            if len(v) != 4:
                raise ValueError(f"{name} to have 4 values (R1, R2, R3, R5), got {len(v)}")
        for a, b, name in ((self.level_scale0, self.level_scale1, ""), (self.level_start_scale0,
                                                                     self.level_start_scale1, "start_")):
            if min(a) < 0 or min(b) < 0 or min(x + y for x, y in zip(a, b, strict=True)) <= 0:
                raise ValueError(f"level_{name}scale0 and level_{name}scale1 to be >= 0, not both 0 for a residual")
        if min(self.weibull_k) <= 0 or min(self.weibull_b) <= 0:
            raise ValueError("weibull_k and weibull_b to be positive")
        for name in ("reset_axis_r", "reset_axis_slope"):
            v = getattr(self, name)
            if len(v) != 2 or min(v) <= 0:
                raise ValueError(f"{name} to have 2 positive values (R1, R2)")
        bad = [r for r in self.alarm_residuals if r not in RESIDUALS]
        if bad or not self.alarm_residuals:
            raise ValueError(f"alarm_residuals to be a non-empty subset of {list(RESIDUALS)}, got {bad}")


def thrust_model(profile: Any, p: AirspeedParams) -> ThrustModel:
    af = profile.airframe
    return ThrustModel(mass=af.mass, wing_area=af.wing_area, prop_diameter=af.prop_diameter, k_t0=p.k_t0,
                       k_t1=p.k_t1)




# --- named constants of the pipeline (not tuning: each has its reason)
#: ``rho`` or ``alt`` older than this is not used for the density (ISA sea level instead): both are
#: slow signals, a few telemetry periods old they still describe the air the aircraft flies in [s]
DENSITY_MAX_AGE_S = 5.0
#: at the start of a flight the observer starts at the thrust-model airspeed (the pitot may already
#: be blocked) unless that is this far from the ground speed: then the aircraft is still
#: accelerating on the launch, not in equilibrium (15 m/s is beyond the envelope's winds) [m/s]
MODEL_START_MAX_GAP = 15.0
#: the least-squares wind triangle is solved every this many samples (1 s at 25 Hz): a solve
#: costs more than a step and the wind's sigma shrinks slowly
WIND_SOLVE_EVERY = 25
#: floors of the starting wind's 1-sigma [m/s] and of the wind speed that scales the
#: direction variance [m/s] when the EKF starts from the least-squares wind
WIND_SIGMA_FLOOR = 0.1
WIND_SPEED_FLOOR = 1.0
#: the coordinated-flight load factor 1/cos(roll) of the turbulence index is capped at 2
#: (60 deg bank): beyond that the aircraft is not in a coordinated turn
LOAD_FACTOR_COS_FLOOR = 0.5
#: lambda of R2's share lambda/(L + lambda) of a pitot bias is clipped to this range [1/s]:
#: the model's damping is ~0.05-0.2 1/s in cruise (thrust_observer doc)
DAMPING_RANGE = (0.01, 1.0)
#: a GPS diagnosis needs R2's level below this fraction of the share of R1's level a pitot fault
#: would give it (otherwise a pitot fault in rough air would be called a GPS fault)
GPS_QUIET_R2_FRACTION = 0.5
#: GPS velocity counts as consistent with the position below this fraction of gps_check_threshold
#: (between that and the threshold it is neither: hysteresis)
GPS_CONSISTENT_FRACTION = 0.5
#: the fault estimate is the median of at least this many raw samples (0.5 s at 25 Hz)
ESTIMATE_MIN_SAMPLES = 12
