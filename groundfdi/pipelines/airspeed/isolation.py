"""Isolation by fault hypotheses, and the reset-to-normal test (47)-(48).

Detection is Table II's (``checks.decide``); which fault it is, is decided by comparing
hypotheses (methods/hypotheses.py) on the residual levels (R1, R2, R5; R3 = R2 - R1 adds
nothing), each with its noise level now (``isolation_sigma_fraction`` of its current level
threshold). A fault of size b implies (the thrust observer in steady state, thrust_observer doc;
share = lambda/(L + lambda), lambda the model's damping, L the observer gain)::

                    R1     R2       R5 [m/s^2]
    pitot bias b    b      c b      (lambda/share) c b   0 <= c <= share: R2, R5 evaluate the model at
                                                      the pitot's airspeed (c = share), less what the
                                                      observer's adaptation learnt of it (down to 0)
    propulsion e    0      e        (lambda/share) e     a thrust-model error never reaches R1
    GPS velocity g  g      0        0

Pitot and propulsion agree in R2 and R5 (same ratio): only R1 separates them, by its size
against the b >= R2/share a pitot fault would give it. Pitot and GPS agree where the pitot's R2
was learnt away (c = 0): the GPS position check, when it runs, separates them (consistent
excludes GPS, inconsistent everything but GPS); without it they stay unisolated. Table II's signatures still
gate each diagnosis (pitot: R1 + R2; propulsion: R2 + R3 with R1 below its freeze fraction;
GPS: R1 + R3 or the GPS check), and each needs its hypothesis to beat the others by
``isolation_margin`` (2 ln of the likelihood ratio). A signature held ``isolation_hold_s`` whose
hypothesis does not beat the others clearly is ``airspeed_inconsistent``: a warning, upgraded by
a later clear decision, never a guessed critical.

Without a thrust model (``Signatures.thrust`` False: a governed constant-speed propeller, whose
thrust is no function of shaft speed and airspeed) R2 and R5 carry no weight, propulsion is no
hypothesis, and R1 alone is the detection: the pitot where the GPS check finds the GPS consistent,
otherwise ``airspeed_inconsistent`` (pitot or GPS).

The pitot-only tests (``response.py``: the pitot does not follow the IMU's accelerations, frozen or
lagging; ``triangle.py``: a bias against the GPS wind triangle with the scale fixed) implicate the
pitot only: ``pitot_only_misfit`` is added to the misfits of propulsion and GPS, and z (test over
threshold) >= 1 is a pitot signature of its own (held as the others).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from ...methods.hypotheses import Fit, decide
from ...methods.hypotheses import fit as fit_signature
from ...methods.reset_test import ResetTest
from .checks import Decisions, LevelState, Triple
from .params import GPS_QUIET_R2_FRACTION, RESIDUALS, AirspeedParams

#: the unisolated diagnosis (a warning)
INCONSISTENT = "airspeed_inconsistent"
#: the hypotheses compared, in the order the verdicts list them
HYPOTHESES = ("airspeed_sensor", "propulsion", "gps")


class Signatures(NamedTuple):
    """What the hypotheses' signatures need from the model now."""

    share: float  # R2's share of a pitot bias
    damping: float  # lambda [1/s]: R5's response per m/s of pitot bias
    r1_armed: bool  # R1 is a residual (the wind is known)
    thrust: bool = True  # the thrust-model residuals R2, R5 carry evidence (False: constant-speed propeller)
    #: the pitot-only tests' z (the larger of response.py's and triangle.py's): >= 1 the pitot's signature
    pitot_only: float = 0.0
    #: their misfit of every hypothesis but the pitot's (2 ln LR units; ``pitot_only_misfit``)
    pitot_misfit: float = 0.0


class Isolation(NamedTuple):
    diagnosis: str | None  # a fault, INCONSISTENT, or None
    since: dict[str, float]  # the signatures' new hold timers (name -> since when)
    fits: dict[str, Fit]  # each hypothesis's size and misfit
    candidates: tuple[str, ...]  # the hypotheses within the margin of the best, best first


def pitot_only_misfit(p: AirspeedParams, response_z: float, bias: float, bias_sd: float) -> float:
    """What the pitot-only tests say against every hypothesis but the pitot's, in 2 ln LR: the response
    test's (z / sigma fraction)^2 (weighted as the levels are), and the triangle's bias beyond the
    fault-free spread of the calibrated scale, e = |b| - threshold / margin (the largest fault-free
    |b| - 3 sd of the calibration flights), e^2 / (sd^2 + (sigma fraction x that spread)^2). Within the
    spread the triangle says nothing: counted there, a -1.2 m/s estimate (what fault-free flights reach)
    turned a later detection of the high-wing's engine power drop into a wrong pitot critical."""
    f = p.isolation_sigma_fraction
    out = (response_z / f) ** 2 if response_z > 0.0 else 0.0
    h = p.triangle_threshold
    if bias == bias and bias_sd == bias_sd and math.isfinite(h) and h > 0.0:
        spread = h / p.triangle_margin
        excess = abs(bias) - spread
        if excess > 0.0:
            out += excess * excess / (bias_sd * bias_sd + (f * spread) ** 2)
    return out


def hypotheses(p: AirspeedParams, lv: LevelState, sg: Signatures, gps_state: int) -> dict[str, Fit]:
    """Each hypothesis's size and misfit on the levels of R1, R2, R5."""
    f = p.isolation_sigma_fraction
    h = lv.h
    y = (lv.level[0], lv.level[1], lv.level[3])
    sigma = (f * h[0] if sg.r1_armed else math.inf, f * h[1] if sg.thrust else math.inf,
             f * h[3] if lv.imu and sg.thrust else math.inf)
    share = max(sg.share, 1e-6)
    r5_per_r2 = sg.damping / share
    # a pitot fault present while the observer adapted (from take-off, or slow) is partly learnt into
    # Theta_uu: its R2 (and R5) response lies between 0 and the share; the best of those fits
    pitot = min((fit_signature(y, sigma, (1.0, c, c * r5_per_r2)) for c in (share, 0.5 * share, 0.0)),
                key=lambda f: f.chi2)
    fits = {"airspeed_sensor": pitot,
            "propulsion": fit_signature(y, sigma, (0.0, 1.0, r5_per_r2)),
            "gps": fit_signature(y, sigma, (1.0, 0.0, 0.0))}
    # the pitot-only tests: a misfit of every hypothesis but the pitot's (a thrust-model or GPS error moves
    # the aircraft and the pitot together and leaves the fixed-scale triangle alone)
    if sg.pitot_misfit > 0.0:
        for k in ("propulsion", "gps"):
            fits[k] = Fit(fits[k].size, fits[k].chi2 + sg.pitot_misfit)
    excluded = ("gps",) if gps_state > 0 else (("airspeed_sensor", "propulsion") if gps_state < 0 else ())
    if not sg.thrust:  # no thrust model to be off: propulsion is not diagnosable
        excluded += ("propulsion",)
    for k in excluded:
        fits[k] = Fit(fits[k].size, math.inf)
    return fits


def isolate(p: AirspeedParams, dec: Decisions, g: Triple, gam: Triple, lv: LevelState, sg: Signatures,
            gps_state: int, since: Mapping[str, float], t: float) -> Isolation:
    """The diagnosis this step (or None), the new hold timers and the hypotheses' fits."""
    d = dec.d
    fits = hypotheses(p, lv, sg, gps_state)
    best, near = decide(fits, p.isolation_margin)
    alarm = _indices(tuple(p.alarm_residuals))
    if p.alarm_rule == "all":
        pitot_rule = all(dec.joint[i] for i in alarm)
    else:
        pitot_rule = any(d[i] for i in alarm) and not (d[2] and not (d[0] and d[1]))
    if pitot_rule and best == "airspeed_sensor":
        return Isolation("airspeed_sensor", dict(since), fits, near)
    ff, lf = p.freeze_fraction, p.level_freeze_fraction
    z1, z2, _, z5 = lv.z
    level = lv.level
    quiet1 = g[0] < ff * gam[0] and z1 < lf
    # R2 quiet for a GPS diagnosis: below its freeze level and nearer 0 than the share of R1's level a
    # pitot fault would give it (without a thrust model, R2 says nothing: never quiet, never loud)
    quiet2 = sg.thrust and (g[1] < ff * gam[1] and z2 < lf
                            and abs(level[1]) < GPS_QUIET_R2_FRACTION * sg.share * abs(level[0]) and z5 < lf)
    if gps_state == 0:  # no position check: Table II through R2 (and R5)
        gps_on, pitot_on = d[0] and (d[2] or dec.level_only[0]) and quiet2, False
    else:  # R1 fired: the GPS check says whether it is the GPS or (GPS consistent) the pitot
        gps_on = d[0] and gps_state < 0
        # (R1's own tests, not the scale guard alone: a scale estimate that wandered in rough air
        # with GPS consistent is not enough to call the pitot)
        pitot_on = dec.r1_tested and gps_state > 0 and (quiet2 or not sg.thrust)
    propulsion_on = d[1] and (d[2] or dec.level_only[1]) and quiet1
    # the pitot-only tests (frozen, lagging, biased against the triangle), whatever R1 and R2 say
    pitot_on = pitot_on or sg.pitot_only >= 1.0
    # without the thrust model R1 alone is the detection (pitot or GPS until the GPS check separates them)
    unisolated = pitot_rule or gps_on or propulsion_on or pitot_on or (not sg.thrust and dec.r1_tested)
    signatures = (("gps", gps_on), ("propulsion", propulsion_on), ("airspeed_sensor", pitot_on),
                  (INCONSISTENT, unisolated))
    if not (since or any(on for _, on in signatures)):
        return Isolation(None, {}, fits, near)
    out = dict(since)
    for name, on in signatures:
        if not on:
            out.pop(name, None)
        # a signature held long enough is decided at the first step its hypothesis is the clear best
        elif t - out.setdefault(name, t) >= p.isolation_hold_s and name in (best, INCONSISTENT):
            return Isolation(name, out, fits, near)
    return Isolation(None, out, fits, near)


@functools.cache
def _indices(residuals: tuple[str, ...]) -> tuple[int, ...]:
    return tuple(RESIDUALS.index(r) for r in residuals)


def evidence(diagnosis: str, dec: Decisions, gps_state: int, response: bool = False,
             triangle: bool = False) -> tuple[str, ...]:
    """The tests that decided ("R1", "R2", "R3", "R5", the GPS check's "GPSok" / "GPSbad", "IMU": the
    pitot does not follow the IMU's accelerations, "TRI": biased against the fixed-scale triangle)."""
    fired = dec.joint if diagnosis == "airspeed_sensor" else dec.d
    names = tuple(f"R{i + 1}" for i in range(3) if fired[i]) + (("R5",) if dec.r5 else ())
    if gps_state:
        names += ("GPSok",) if gps_state > 0 else ("GPSbad",)
    if response:
        names += ("IMU",)
    if triangle:
        names += ("TRI",)
    return names


class ResetToNormal:
    """(47)-(48) on R1, R2 and H0 on every test, together for ``reset_hold_s``, clear a diagnosis."""

    def __init__(self, p: AirspeedParams) -> None:
        self.p = p
        self.test = ResetTest(2, p.reset_window, np.asarray(p.reset_axis_r), np.asarray(p.reset_axis_slope))
        self._normal_since: float | None = None

    def restart(self) -> None:
        self.test.reset()

    def arm(self) -> None:
        """A new diagnosis: normal must hold from now."""
        self._normal_since = None

    def update(self, t: float, r1: float, r2: float, half: bool) -> tuple[np.ndarray, bool]:
        """(r4 of R1 and R2, True when the diagnosis is to be cleared)."""
        self.test.push(t, np.array((r1, r2)))
        r4 = self.test.update()
        if not (bool(np.all(r4 <= 1.0)) and not half):
            self._normal_since = None
            return r4, False
        if self._normal_since is None:
            self._normal_since = t
        if t - self._normal_since >= self.p.reset_hold_s:
            self.test.reset()
            return r4, True
        return r4, False
