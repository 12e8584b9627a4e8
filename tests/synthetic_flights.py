"""Seeded stand-ins for the airspeed calibration's kept flights (``calibrate.airspeed_fits.Flight``):
the series the fits read, with bounded, flight-like values, and no replay behind them (tests of
the pooled fits, in this process and on Dask workers)."""

from __future__ import annotations

import numpy as np

from groundfdi.calibrate.airspeed import _CAL_SERIES


def synthetic_flight(seed: int, n: int, dt: float = 0.04) -> tuple[dict[str, np.ndarray], list[float], list[float]]:
    """n armed samples: residuals and levels about 0, GLRT statistics Weibull-like in [0.05, 8],
    turbulence 0.5..1.5, the first tenth in the level test's start window; one pitot scale."""
    rng = np.random.default_rng(seed)
    s: dict[str, np.ndarray] = {"t": np.arange(n) * dt}
    for k in ("r1", "r2", "r3"):
        s[k] = np.cumsum(rng.normal(0, 0.05, n)) * 0.1 + rng.normal(0, 0.3, n)
        s[f"glrt_{k}"] = np.clip(rng.weibull(1.4 + 0.1 * (seed % 3), n) * (1.0 + 0.05 * seed), 0.05, 8.0)
    for k in ("r1", "r2", "r3", "r5"):
        s[f"level_{k}"] = np.clip(rng.normal(0, 0.2 + 0.02 * seed, n), -1.5, 1.5)
    s["a_hat"] = 1.0 + rng.normal(0, 0.01, n)
    s["theta_uu"] = 0.5 + rng.normal(0, 0.01, n)
    s["turbulence"] = rng.uniform(0.5, 1.5, n) * (1 + 0.1 * seed)
    s["armed"] = np.ones(n)
    s["armed_r1"] = np.ones(n)
    s["level_start"] = np.where(np.arange(n) < n // 10, 3.0, 0.0)
    s["gps_incons"] = rng.uniform(0, 1, n)
    s["gps_incons"][::97] = np.nan
    s["alpha"] = 0.05 + rng.normal(0, 0.01, n)
    s["cx_imu"] = -0.04 + rng.normal(0, 0.01, n)
    s["response_g"] = rng.uniform(-10.0, 25.0, n)
    s["response_g"][: n // 20] = np.nan  # the response test's window filling
    s["triangle_lo"] = np.where(np.arange(n) < n // 5, np.nan, rng.uniform(-0.5, 1.0, n))  # heading not turned yet
    assert set(_CAL_SERIES) <= set(s)
    return s, [1.0 + 0.01 * rng.normal()], []
