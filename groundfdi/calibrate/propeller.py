"""Is the propeller governed? The calibration's check of ``[airframe] propeller`` against the logs.

A fixed-pitch propeller absorbs P ~ rho n^3 D^5 C_P(J): more throttle, more shaft speed. A
constant-speed propeller's governor holds the shaft speed and moves the blade angle instead, so
thrust is no function of shaft speed and airspeed and the thrust law (3) of the ``airspeed``
pipeline does not hold (its R2, R3, R5 then decide nothing). The check: how the engine speed
follows the throttle in flight, d ln(n) / d throttle over short intervals.
"""

from __future__ import annotations

import math

import numpy as np

from .driver import SignalStream

#: the propeller check: shaft-speed change over this interval against the throttle change [s]
GOVERNOR_LAG_S = 5.0
#: ... counting only throttle changes above this (0..1) and needing this many of them
GOVERNOR_MIN_STEP, GOVERNOR_MIN_PAIRS = 0.05, 20
#: below this d ln(n) / d throttle the shaft speed does not follow the throttle: a governed
#: constant-speed propeller. A fixed-pitch propeller absorbs P ~ n^3 (C_P(J) slowly varying), so
#: d ln n / d throttle ~ 1 / (3 throttle) ~ 0.5 at 70 % throttle; 0.1 is a fifth of that
GOVERNED_SLOPE = 0.1


def shaft_speed_response(st: SignalStream, min_speed: float) -> tuple[float, int]:
    """(least-squares d ln(n) / d throttle over ``GOVERNOR_LAG_S`` differences in flight, pairs used):
    how the engine speed follows the throttle (nan, 0 without both signals or enough throttle moves)."""
    t, names, idx, val = st
    if not {"engine_speed", "throttle", "groundspeed"} <= set(names):
        return math.nan, 0
    sig = {k: (t[idx == names.index(k)], val[idx == names.index(k)]) for k in ("engine_speed", "throttle",
                                                                              "groundspeed")}
    t0 = max(x[0][0] for x in sig.values() if x[0].size)
    t1 = min(x[0][-1] for x in sig.values() if x[0].size)
    if t1 - t0 < 10 * GOVERNOR_LAG_S:
        return math.nan, 0
    grid = np.arange(t0, t1, 1.0)
    n, thr, vg = (np.interp(grid, *sig[k]) for k in ("engine_speed", "throttle", "groundspeed"))
    lag = int(GOVERNOR_LAG_S)
    fly = (vg > min_speed) & (n > 0.0)
    ok = fly[lag:] & fly[:-lag]
    d_thr = thr[lag:] - thr[:-lag]
    d_ln = np.log(np.maximum(n[lag:], 1e-6)) - np.log(np.maximum(n[:-lag], 1e-6))
    ok &= np.abs(d_thr) > GOVERNOR_MIN_STEP
    if ok.sum() < GOVERNOR_MIN_PAIRS:
        return math.nan, int(ok.sum())
    return float(np.sum(d_thr[ok] * d_ln[ok]) / np.sum(d_thr[ok] ** 2)), int(ok.sum())


def propeller_check(slopes: list[float], declared: str) -> tuple[str | None, str]:
    """(the propeller type the logs show where it differs from ``declared``, else None; report line)."""
    good = [x for x in slopes if math.isfinite(x)]
    if not good:
        return None, ("propeller: no throttle and engine speed moves in the logs to check "
                      f"[airframe] propeller = {declared!r} against")
    med = float(np.median(good))
    seen = "constant_speed" if med < GOVERNED_SLOPE else "fixed_pitch"
    line = (f"propeller: engine speed against throttle d ln(n)/d throttle = {med:.3f} (median of {len(good)} "
            f"logs, {min(good):.3f}..{max(good):.3f}; below {GOVERNED_SLOPE:g}: governed) -> {seen}")
    if seen == declared:
        return None, line + ", as the profile says"
    if seen == "constant_speed":
        return seen, (line + f"; the profile says {declared!r}: writes [airframe] propeller = 'constant_speed' "
                      "(the thrust-model residuals R2, R3, R5 then decide nothing: propulsion not diagnosable)")
    return None, line + f"; the profile says {declared!r}: kept (a declared governor is believed)"
