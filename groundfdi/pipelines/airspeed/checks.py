"""The checks of the ``airspeed`` pipeline: each owns its test, its flags and its timers.

``GlrtCheck``      whitened block means through the sliding Cauchy GLRT (39)-(42) against the
                   (weather-following) Weibull thresholds (43)-(44)
``LevelCheck``     EMA levels of R1, R2, R3, R5 against the envelope of fault-free levels
                   (methods/level_test.py), with the start window after each residual is armed
``ParameterGuard`` the adapted a_hat and Theta_uu against their calibrated values
``GpsCheck``       GPS velocity against GPS position (methods/gps_consistency.py)

``decide`` turns their outputs into one frozen ``Decisions`` value per step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ...methods.glrt import PreWhitener, SlidingCauchyGLRT
from ...methods.gps_consistency import GpsConsistency
from ...methods.level_test import LevelTest
from ...methods.weibull_threshold import WeatherFollowingThreshold, p_fa_per_decision
from ...signals import SignalState
from .params import GPS_CONSISTENT_FRACTION, AirspeedParams

Triple = tuple[float, float, float]
Flags = tuple[bool, bool, bool]


class GlrtCheck:
    """R1-R3's GLRT statistics g_i and thresholds gamma_i(s)."""

    def __init__(self, p: AirspeedParams) -> None:
        order = max(len(p.ar_r1), len(p.ar_r2), len(p.ar_r3))
        phi = np.zeros((3, order))
        for i, c in enumerate((p.ar_r1, p.ar_r2, p.ar_r3)):
            phi[i, : len(c)] = c
        self.whitener = PreWhitener(phi)
        self.glrt = SlidingCauchyGLRT(3, p.window, p.glrt_iterations)
        p_fa = p_fa_per_decision(p.pfa_per_hour, p.window * p.block * p.sample_interval_s)
        weather = p.threshold_mode == "weather"
        self.gammas = [
            WeatherFollowingThreshold(p.weibull_b[i], p.weibull_k[i], p_fa, p.weather_ref,
                                      p.weather_exponent[i] if weather else 0.0, p.weather_ratio_lo,
                                      p.weather_ratio_hi)
            for i in range(3)
        ]
        self._turb = math.nan
        self.gamma: Triple = (math.inf, math.inf, math.inf)

    def reset(self) -> None:
        self.whitener.reset()
        self.glrt.reset()

    @property
    def ready(self) -> bool:
        return self.glrt.ready

    def update(self, block: np.ndarray | None, turbulence: float) -> Triple:
        """Step the GLRT with a completed block; returns (g1, g2, g3). The thresholds follow the
        turbulence index (recomputed only when it moves: it moves at the IMU rate)."""
        g = self.glrt.step(self.whitener(block)) if block is not None else self.glrt.stat
        if turbulence != self._turb:
            self._turb = turbulence
            self.gamma = (self.gammas[0](turbulence), self.gammas[1](turbulence), self.gammas[2](turbulence))
        return float(g[0]), float(g[1]), float(g[2])


class LevelState(NamedTuple):
    z: tuple[float, float, float, float]  # |level_i| / h_i for R1, R2, R3, R5 (0: test off or not filled)
    level: list[float]  # the EMA levels
    h: list[float]  # their thresholds
    start1: bool  # R1 (and R3) in their start window
    start2: bool  # R2 (and R5) in theirs
    imu: bool = False  # R5 is level-tested (the IMU has been seen)


class LevelCheck:
    """Level (mean-shift) test of R1, R2, R3, R5 beside the GLRT (not in the paper)."""

    def __init__(self, p: AirspeedParams) -> None:
        self.p = p
        taus = (p.level_tau_s, p.level_tau_s, p.level_tau_s, p.imu_level_tau_s)
        self.test = LevelTest(4, taus, p.level_k, p.level_scale0, p.level_scale1)
        self._turb = math.nan
        self._h: list[float] = [math.inf] * 4
        self._h_start: list[float] = [math.inf] * 4
        self._t_arm = [math.inf, math.inf]  # when R2 (flight + arm delay) and R1 (wind known) were armed
        self._imu_seen = False

    def reset(self) -> None:
        self.test.reset()
        self._t_arm = [math.inf, math.inf]

    def reset_r1(self) -> None:
        self.test.reset_one(0)

    def update(self, t: float, dt: float, r: tuple[float, float, float, float], armed: bool, armed_r1: bool,
               turbulence: float) -> LevelState:
        """``r`` = (R1, R2, R3, R5); a nan R5 (no fresh ax) leaves R5's level where it is."""
        p = self.p
        test = self.test
        imu = r[3] == r[3]
        if not imu:
            r = (r[0], r[1], r[2], test.level[3])
        if turbulence != self._turb:
            self._turb = turbulence
            s = min(max(turbulence, p.weather_ratio_lo * p.weather_ref), p.weather_ratio_hi * p.weather_ref)
            self._h = test.thresholds(s)
            self._h_start = test.thresholds(s, p.level_start_scale0, p.level_start_scale1)
        lv = test.update(r, dt)
        h = self._h
        t_arm = self._t_arm
        if armed and t_arm[0] == math.inf:
            t_arm[0] = t
        if armed_r1 and t_arm[1] == math.inf:
            t_arm[1] = t
        start1, start2 = t - t_arm[1] < p.level_start_s, t - t_arm[0] < p.level_start_s
        if start1 or start2:
            hs = self._h_start
            h = [hs[0] if start1 else h[0], hs[1] if start2 else h[1], hs[2] if start1 else h[2],
                 hs[3] if start2 else h[3]]
        if p.level_test and test.ready:
            z = (abs(lv[0]) / h[0], abs(lv[1]) / h[1], abs(lv[2]) / h[2],
                 abs(lv[3]) / h[3] if p.imu_residual and self._imu_seen else 0.0)
        else:
            z = (0.0, 0.0, 0.0, 0.0)
        self._imu_seen = self._imu_seen or imu
        return LevelState(z, lv, h, start1, start2, p.imu_residual and self._imu_seen)


class ParameterGuard:
    """A slow leak is not learned away: a_hat or Theta_uu drifting from their calibrated values
    count as R1 / R2 evidence."""

    def __init__(self, p: AirspeedParams) -> None:
        self.p = p

    def update(self, a_hat: float, theta_uu: float, armed: bool, armed_r1: bool) -> tuple[bool, bool]:
        p = self.p
        return (armed_r1 and abs(a_hat - p.scale0) > p.scale_guard,
                armed and abs(theta_uu - p.theta_uu0) > p.theta_guard)


class GpsCheck:
    """GPS velocity against GPS position of the same source: -1 inconsistent (the GPS signature),
    +1 consistent (GPS ruled out), 0 unknown."""

    def __init__(self, p: AirspeedParams) -> None:
        self.p = p
        self.consistency = GpsConsistency(p.gps_check_window_s)
        self._t_fix = -math.inf

    def reset(self) -> None:
        self.consistency.reset()

    def update(self, t: float, sig: SignalState, vg: float, course: float) -> tuple[int, float | None]:
        """(state, inconsistency in m/s); the inconsistency is None while the check does not run."""
        p = self.p
        val = sig.value
        if not (p.gps_check and "lat" in val):
            return 0, None
        t_fix = sig.time["lat"]
        if t_fix > self._t_fix and "lon" in val:
            self._t_fix = t_fix
            self.consistency.update(t_fix, val["lat"], val["lon"], vg, course)
        e = self.consistency.value
        state = 0
        if t - self._t_fix <= p.gps_max_age_s and e == e:
            thr = p.gps_check_threshold
            state = -1 if e > thr else (1 if e < GPS_CONSISTENT_FRACTION * thr else 0)
        return state, e


class Decisions(NamedTuple):
    """One step's decisions of all checks together."""

    d: Flags  # H1 of R1, R2 (with R5), R3
    joint: Flags  # the same with the operator alarm's joint level (= d at alarm_joint_level 1)
    level_only: tuple[bool, bool]  # R1's, R2's (or R5's) level test alone
    r1_tested: bool  # R1's own tests (without the scale guard)
    r5: bool  # R5's level above its threshold
    half: bool  # some test past its freeze fraction: halt adaptation (Sec. VIII)
    low: bool  # every test below its unfreeze fraction and no guard: adaptation may resume
    guards: tuple[bool, bool]  # scale and Theta_uu guard


def decide(p: AirspeedParams, g: Triple, gam: Triple, lv: LevelState, guards: tuple[bool, bool], armed: bool,
           armed_r1: bool, thrust: bool = True) -> Decisions:
    """``thrust`` False: the thrust-model residuals (R2, R3 = R2 - R1, R5, the Theta_uu guard) carry no
    evidence (a constant-speed propeller: thrust is no function of shaft speed and airspeed) and
    decide nothing, freeze nothing."""
    g1, g2, g3 = g
    z1, z2, z3, z5 = lv.z
    scale_dev, theta_dev = guards
    if not thrust:
        g2 = g3 = z2 = z3 = z5 = 0.0
        theta_dev = False
    # R2's decision includes R5's: both compare the pitot with the thrust model (R5 through the measured
    # specific force, which gusts hardly reach)
    d = (armed_r1 and (g1 > gam[0] or z1 > 1.0 or scale_dev),
         armed and (g2 > gam[1] or z2 > 1.0 or z5 > 1.0 or theta_dev), armed_r1 and (g3 > gam[2] or z3 > 1.0))
    jl = p.alarm_joint_level
    joint = d if jl >= 1.0 else (armed_r1 and (g1 > jl * gam[0] or z1 > 1.0 or scale_dev),
                                 armed and (g2 > jl * gam[1] or z2 > 1.0 or z5 > 1.0 or theta_dev), d[2])
    ff, lf = p.freeze_fraction, p.level_freeze_fraction
    # in their start window the residuals decide but do not freeze: the wind and the drag parameter of
    # a new airframe must be allowed to settle (a freeze there held them at their first guesses, and
    # the airframe's own drag then looked like a fault for the rest of the flight)
    # without a thrust model R1's level does not freeze either: the freeze keeps R3 independent of the pitot
    # (Sec. VIII), and there is no R3; a wind estimate frozen at 0.6 of R1's threshold turns its error into
    # an R1 that swings with the heading, beyond the envelope calibrated with the EKF adapting (the tourer's
    # R1 + GPSok false alarms). R1's GLRT at gamma/2 (the paper's rule) and the scale guard still freeze
    r1_level_freezes = z1 > lf if thrust else False
    half = (armed_r1 and not lv.start1 and (g1 > ff * gam[0] or g3 > ff * gam[2] or r1_level_freezes or z3 > lf
                                            or scale_dev)) or (
        armed and not lv.start2 and (g2 > ff * gam[1] or z2 > lf or z5 > lf or theta_dev))
    uf = p.unfreeze_fraction
    low = (not (scale_dev or theta_dev) and g1 < uf * gam[0] and g2 < uf * gam[1] and g3 < uf * gam[2]
           and max(z1, z2, z3, z5) < uf)
    return Decisions(d, joint, (armed_r1 and z1 > 1.0, armed and (z2 > 1.0 or z5 > 1.0)),
                     armed_r1 and (g1 > gam[0] or z1 > 1.0), z5 > 1.0, half, low, (scale_dev, theta_dev))
