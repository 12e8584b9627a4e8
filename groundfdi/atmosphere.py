"""ISA atmosphere and airspeed conversions (troposphere, below 11 km)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

RHO0 = 1.225  # kg/m^3, ISA sea level
P0 = 101325.0  # Pa
T0 = 288.15  # K
LAPSE = 0.0065  # K/m
R_AIR = 287.05287  # J/(kg K)
G0 = 9.80665
_EXP = G0 / (R_AIR * LAPSE)  # 5.2559


def isa_density(alt_m: float) -> float:
    """ISA density at geopotential altitude ``alt_m`` (clamped to 0..11 km)."""
    h = min(max(alt_m, -500.0), 11000.0)
    theta = 1.0 - LAPSE * h / T0
    return RHO0 * theta ** (_EXP - 1.0)


def density(press_abs: float, temperature: float) -> float:
    """Ideal-gas density from static pressure [Pa] and temperature [K]."""
    return press_abs / (R_AIR * temperature)


def tas_from_ias(ias: float, rho: float) -> float:
    return ias * math.sqrt(RHO0 / rho)


def ias_from_tas(tas: float, rho: float) -> float:
    return tas * math.sqrt(rho / RHO0)


def airspeed_from_dp(press_diff: Any, rho: float = RHO0) -> Any:
    """Incompressible pitot airspeed sqrt(2 dp / rho) (negative dp reads 0), of a float or an array."""
    if isinstance(press_diff, np.ndarray):
        return np.sqrt(2.0 * np.maximum(press_diff, 0.0) / rho)
    return math.sqrt(2.0 * max(press_diff, 0.0) / rho)
