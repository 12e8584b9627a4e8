"""Parameters of the ``airdata`` pipeline (``[pipelines.airdata]``): the ATS-UKF's noise levels and
logic (Lu et al. 2016), our additions (docs/airdata.md), and the builders of the filter's parts."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..alarms import AlarmPolicy
from ..methods.airdata_model import VaneModel
from ..methods.ats_ukf import AtsConfig, UkfTuning
from ..methods.synthetic_angles import SyntheticAngleMonitor, SyntheticConfig
from ..schema import param

LU = "Lu et al. 2016"


def _three(name: str, v: list[float]) -> None:
    if len(v) != 3:
        raise ValueError(f"{name}: 3 values [V, alpha, beta], got {len(v)}")


@dataclass
class AirdataParams:
    """ATS-UKF air-data fault diagnosis (Lu et al. 2016)."""

    alpha0: float = param(0.8, doc="sigma-point spread alpha_0 of (31)", lo=1e-3, hi=1.0, source=LU + " III A")
    beta0: float = param(2.0, doc="sigma-point prior-distribution factor beta_0 of (31)", lo=0.0,
                         source=LU + " III A")
    kappa: float = param(0.0, doc="secondary sigma-point scaling kappa of (31)", source=LU + " III A")
    sigma_accel: float = param(1e-3, doc="IMU specific-force noise sigma_wx,y,z", units="m/s^2", lo=0.0,
                               source=LU + " after (50)")
    sigma_gyro: float = param(1.8e-5, doc="IMU rate noise sigma_wp,q,r", units="rad/s", lo=0.0,
                              source=LU + " after (50)")
    sigma_airspeed: float = param(0.1, doc="airspeed noise sigma_vV", units="m/s", lo=1e-6,
                                  source=LU + " after (50)")
    sigma_vane: float = param(0.0018, doc="AoA / sideslip vane noise", units="rad", lo=1e-9,
                              source=LU + " after (50)")
    sigma_attitude: float = param(0.0018, doc="Euler-angle noise", units="rad", lo=1e-9,
                                  source=LU + " after (50)")
    q_air: list[float] = param([0.0, 0.0, 0.0], doc="extra random-walk noise density on V, alpha, beta "
                               "for air-mass motion (turbulence) the kinematic model does not see "
                               "[m/s/sqrt(s), rad/sqrt(s), rad/sqrt(s)]; 0 = the paper")
    integrator: str = param("heun", doc="integration of the sigma points over the sample interval (32): "
                            "heun (trapezoid) or rk4", choices=("heun", "rk4"))
    init_state: list[float] = param([], doc="initial state [V, alpha, beta, phi, theta, psi]; "
                                    "empty = the first measurements")
    p0: list[float] = param([1e4, 1e-2, 1e-2, 1e-2, 1e-2, 1e-2], doc="initial covariance diagonal P_0")
    window: int = param(10, doc="innovation-covariance window N of (66)", units="samples", lo=2)
    eta: list[float] = param([5e-3, 2e-5, 2e-5], doc="stop of the initial update: |Delta C_ii| < eta_i (65)",
                             source=LU + " III D")
    threshold: list[float] = param([0.2, 1e-4, 5e-5], doc="FDI thresholds T_i on C_ii [m^2/s^2, rad^2, rad^2]",
                                   source=LU + " III D")
    adapt_thresholds: bool = param(False, doc="thresholds follow the weather: T_i + k_i I^2 with I^2 the "
                                   "accelerometers' turbulence index (methods.turbulence_index) and k_i = "
                                   "turbulence_gain; calibrate then fits T_i (calm air) and k_i; false = the "
                                   "paper's fixed T")
    turbulence_gain: list[float] = param([0.0, 0.0, 0.0], doc="k_i of T_i + k_i I^2 [T's unit per m^2/s^4], "
                                         "fitted by calibrate")
    turbulence_tau_s: list[float] = param([0.5, 5.0, 20.0], doc="time constants of the turbulence index: "
                                          "vibration out, manoeuvres out, mean", units="s")
    variant: str = param("ats", doc="ats = ATS-UKF; rts, ukf = the paper's comparison filters (no FDI)",
                         choices=("ats", "rts", "ukf"))
    fault_columns: str = param("flagged", doc="faults the three-step update estimates: the flagged "
                               "sensors, or all three", choices=("flagged", "all"))
    rewind_s: float = param(5.0, doc="at a new detection, undo the state corrections the sensor's "
                            "innovations made in the last rewind_s (the fault leaking in before it "
                            "was detected); 0 = the paper", units="s", lo=0.0)
    hold_z: float = param(3.0, doc="a flagged sensor stays flagged while the window mean of its fault "
                          "estimate f_hat exceeds hold_z times its standard deviation sqrt(P^f) (a "
                          "standing fault is not reported cleared); 0 = the paper (C_ii > T_i alone)",
                          lo=0.0)
    measurement_model: str = param("simple", doc="simple = (19)-(24); vane = real-life boom model "
                                   "(68)-(70)", choices=("simple", "vane"))
    c_alpha0: float = param(0.0, doc="alpha vane offset C_alpha0 (69)", units="rad")
    c_up: float = param(0.0, doc="up-wash factor C_up (69)")
    x_alpha: float = param(0.0, doc="alpha vane position term x_alpha of (69) (paper's sign)", units="m")
    c_beta0: float = param(0.0, doc="beta vane offset C_beta0 (70)", units="rad")
    c_si: float = param(0.0, doc="side-wash factor C_si (70)")
    x_beta: float = param(0.0, doc="beta vane position term x_beta of (70) (paper's sign)", units="m")
    z_beta: float = param(0.0, doc="beta vane position term z_beta of (70)", units="m")
    y_alpha: float = param(0.0, doc="alpha vane lateral position term (minus the vane's y; a right "
                           "wing-tip boom is negative): the vane sees alpha - y_alpha p / V; 0 = the "
                           "paper's nose boom", units="m")
    ofc_threshold: list[float] = param([0.5, 0.0087, 0.0087], doc="OFC thresholds +/- a on f_bar "
                                       "[m/s, rad, rad]")
    ofc_window_s: float = param(3.0, doc="OFC sliding window", units="s", lo=0.1)
    ofc_excursions: int = param(3, doc="alternating threshold excursions in the window that make one "
                                "full oscillation", lo=2)
    ofc_hold_s: float = param(0.5, doc="OFC stays on this long after the last excursion", units="s", lo=0.0)
    drift_t: float = param(4.0, doc="slope t-statistic above which a fault is a drift", lo=0.0)
    drift_fraction: float = param(0.25, doc="and the slope explains at least this fraction of the fault",
                                  lo=0.0)
    drift_min_span_s: float = param(0.5, doc="fault-estimate span needed before a kind is called",
                                    units="s", lo=0.0)
    fit_ratio: float = param(1.5, doc="a line fits the fault estimate when its residual variance is "
                             "at most this times the fault-free innovation variance", lo=1.0)
    classify_max_s: float = param(3.0, doc="a detection becomes an active verdict at the latest this "
                                  "long after its start, kind known or not", units="s", lo=0.0)
    flying_only: bool = param(True, doc="diagnose only while the GPS ground speed exceeds the airframe's "
                              "in_flight_speed (0.8 x stall_speed unless set; ground speed is a signal no "
                              "air-data fault touches): on the ground and the take-off run the vanes hang "
                              "in the wind and the model's 1/V does not hold; the filter starts again, "
                              "with a new initial update, once flying")
    stale_after_s: float = param(0.5, doc="a measurement older than this makes the pipeline stale",
                                 units="s", lo=0.01)
    max_gap_s: float = param(0.5, doc="IMU gap after which the filter restarts", units="s", lo=0.01)
    meas_max_lag_s: float = param(0.05, doc="measurements older than this before the filter epoch are "
                                  "not used in its update", units="s", lo=0.0)
    synthetic_angles: bool = param(False, doc="second residual generator (methods.synthetic_angles): the "
                                   "AoA vane against the lift and the flight path, the sideslip vane against "
                                   "the side force; a flag sets the filter's F_A,i. Needs synthetic_coef (fitted "
                                   "by calibrate; until then the regressors are only recorded). Recommended on, "
                                   "before calibrate, for an airframe with AoA and sideslip vanes: on the held-out "
                                   "field flights it detects the vane drifts the filter alone follows, with 0 "
                                   "false alarms in 5.7 h (docs/airdata.md)")
    synthetic_coef: list[float] = param([], doc="15 coefficients [a_0..a_4 lift, k_0..k_4 flight path, "
                                        "b_0..b_4 side force] of the vane models of methods.synthetic_angles, "
                                        "fitted by calibrate (12, the first version's linear models, are read "
                                        "with a_4 = k_4 = b_4 = 0); empty = not fitted")
    synthetic_envelope: list[float] = param([], doc="[lo, hi] of the lift regressor -f_z / qbar [m^2/kg] "
                                            "and of the flight-path alpha [rad] in the calibration "
                                            "flights; outside it the models' quadratic terms go on along their "
                                            "tangent, and above the first no AoA flag is raised (the lift model is "
                                            "not trusted towards the stall where it was not fitted); fitted by "
                                            "calibrate, empty = no limit")
    synthetic_threshold: list[float] = param([0.0175, 0.0175], doc="T_alpha, T_beta on the low-passed, "
                                             "baselined vane-minus-model deviations at high dynamic pressure "
                                             "(fitted by calibrate)", units="rad")
    synthetic_knee: list[float] = param([0.0, 0.0], doc="q_alpha, q_beta: the thresholds are T sqrt(1 + (q / "
                                        "qbar)^2), wider at low dynamic pressure where the accelerometers' noise "
                                        "and the unmodelled forces make a larger angle (fitted by calibrate; 0 = "
                                        "constant T)", units="Pa")
    synthetic_sigma_path: float = param(0.01, doc="fault-free spread of the flight-path deviation (fitted "
                                        "by calibrate)", units="rad", lo=1e-6)
    synthetic_margin: float = param(2.0, doc="log-likelihood ratio by which 'the AoA vane is off' must "
                                    "explain the flight path better than 'the configuration changed'", lo=0.0)
    synthetic_fit_z: float = param(3.0, doc="and explain it within this many sigma_path", lo=0.0)
    synthetic_tau_s: list[float] = param([0.5, 2.0], doc="low-pass time constants of the lift / side-force "
                                         "and of the flight-path residuals (vibration, vane noise and, for the "
                                         "GPS flight path, gusts out)", units="s")
    synthetic_baseline_tau_s: float = param(120.0, doc="slow baseline of each deviation (what the fitted "
                                            "model misses slowly: fuel burn, density), frozen while flagged",
                                            units="s", lo=1.0)
    synthetic_rebase_tau_s: float = param(5.0, doc="the lift baseline's time constant while the flight path "
                                          "says the configuration changed (flaps), not the vane", units="s",
                                          lo=0.1)
    synthetic_settle_s: float = param(20.0, doc="no synthetic-angle flag this long after the filter starts "
                                      "(its low-pass filters settle, the lift-off passes)", units="s", lo=0.0)
    alarm: AlarmPolicy = param(AlarmPolicy(raise_s=0.0, clear_s=2.0),
                               doc="alarm policy (no raise delay: the verdict itself waits until the kind is known)")

    def validate(self) -> None:
        for name in ("q_air", "eta", "threshold", "ofc_threshold", "turbulence_gain", "turbulence_tau_s"):
            _three(name, getattr(self, name))
        if self.synthetic_coef and len(self.synthetic_coef) not in (12, 15):
            raise ValueError(f"synthetic_coef: 15 values (or the linear models' 12) or none, got "
                             f"{len(self.synthetic_coef)}")
        if self.synthetic_envelope and len(self.synthetic_envelope) != 4:
            raise ValueError(f"synthetic_envelope: 4 values [x_lo, x_hi, alpha_lo, alpha_hi] or none, got "
                             f"{len(self.synthetic_envelope)}")
        if len(self.synthetic_knee) != 2 or min(self.synthetic_knee) < 0:
            raise ValueError("synthetic_knee: 2 values >= 0 [alpha, beta]")
        if len(self.synthetic_threshold) != 2 or min(self.synthetic_threshold) <= 0:
            raise ValueError("synthetic_threshold: 2 positive values [alpha, beta]")
        if len(self.synthetic_tau_s) != 2 or min(self.synthetic_tau_s) <= 0:
            raise ValueError("synthetic_tau_s: 2 positive time constants")
        if self.init_state and len(self.init_state) != 6:
            raise ValueError(f"init_state: 6 values or none, got {len(self.init_state)}")
        if len(self.p0) != 6 or min(self.p0) <= 0:
            raise ValueError("p0: 6 positive values")
        if min(self.threshold) <= 0 or min(self.eta) <= 0 or min(self.ofc_threshold) <= 0:
            raise ValueError("threshold, eta and ofc_threshold must be positive")
        if min(self.q_air) < 0 or min(self.turbulence_gain) < 0:
            raise ValueError("q_air and turbulence_gain must be >= 0")
        f, sl, m = self.turbulence_tau_s
        if not 0 < f < sl or m <= 0:
            raise ValueError("turbulence_tau_s: [fast, slow, mean] with 0 < fast < slow and mean > 0")

    # --- builders ---------------------------------------------------------------------
    def tuning(self) -> UkfTuning:
        return UkfTuning(
            sigma_w=(self.sigma_accel,) * 3 + (self.sigma_gyro,) * 3,
            sigma_v=(self.sigma_airspeed, self.sigma_vane, self.sigma_vane) + (self.sigma_attitude,) * 3,
            alpha0=self.alpha0, beta0=self.beta0, kappa=self.kappa,
            q_air=(self.q_air[0], self.q_air[1], self.q_air[2]), integrator=self.integrator)

    def config(self) -> AtsConfig:
        return AtsConfig(window=self.window, eta=(self.eta[0], self.eta[1], self.eta[2]),
                         threshold=(self.threshold[0], self.threshold[1], self.threshold[2]),
                         variant=self.variant, fault_columns=self.fault_columns,
                         rewind_s=self.rewind_s, hold_z=self.hold_z)

    def synthetic(self) -> SyntheticAngleMonitor | None:
        """The second residual generator when switched on (without coefficients it only smooths
        the readings and regressors for calibrate to fit)."""
        if not self.synthetic_angles:
            return None
        cfg = SyntheticConfig(threshold=(self.synthetic_threshold[0], self.synthetic_threshold[1]),
                              knee=(self.synthetic_knee[0], self.synthetic_knee[1]),
                              sigma_path=self.synthetic_sigma_path, margin=self.synthetic_margin,
                              fit_z=self.synthetic_fit_z, tau_s=self.synthetic_tau_s[0],
                              tau_path_s=self.synthetic_tau_s[1], baseline_tau_s=self.synthetic_baseline_tau_s,
                              rebase_tau_s=self.synthetic_rebase_tau_s, settle_s=self.synthetic_settle_s,
                              lift_range=((self.synthetic_envelope[0], self.synthetic_envelope[1])
                                          if self.synthetic_envelope else (-math.inf, math.inf)))
        return SyntheticAngleMonitor(np.array(self.synthetic_coef) if self.synthetic_coef else None, cfg)

    def synthetic_envelope_array(self) -> np.ndarray | None:
        """``synthetic_envelope`` as (2, 2) [[x_lo, x_hi], [alpha_lo, alpha_hi]], None if not set."""
        return np.array(self.synthetic_envelope, float).reshape(2, 2) if self.synthetic_envelope else None

    def vane(self) -> VaneModel | None:
        if self.measurement_model != "vane":
            return None
        return VaneModel(self.c_alpha0, self.c_up, self.x_alpha, self.c_beta0, self.c_si, self.x_beta,
                         self.z_beta, self.y_alpha)
