"""Sideslip and air-data vanes of the light-aircraft simulator (``lightplane``, issue 17): the
evaluation set of the ``airdata`` pipeline, whose truth must not share the pipeline's model.

With ``Flight.vanes`` the body axes are no longer tied to the mean air path laterally: a yaw
offset psi_b (nose right of the mean air path) weathervanes into the air-relative sideslip,
``d psi_b / dt = beta / tau_weathercock - k_adverse d mu / dt`` (directional stability, and the
adverse yaw of a roll entry), so a lateral gust gives a sideslip that the aircraft then turns
into; the side force ``q S C_Y,beta beta`` acts on the path (it shows in the IMU's A_y). A
vertical gust already changes the angle of attack through the lift (``lightplane``).

The vanes sit on a boom at body position r = (x, y, z) (a wing-tip boom has y = half the span):
the local air velocity is v + omega x r, so the vanes see
``alpha_v = (1 + C_up) alpha + C_alpha0 + (p y - q x) / V`` and
``beta_v = (1 + C_si) beta + C_beta0 + (r x - p z) / V`` (up-wash, side-wash, alignment), each
through a first-order vane response (time constant ``tau_vane``), with white noise and a
resolution step. None of this is in the pipeline's kinematic model (12)-(17) or its vane model
(68)-(70) (no y, no vane lag, no turbulence).

Faults on the readings (``VANE_KINDS``): bias (``magnitude``), drift (``rate`` per second up to
``magnitude``), oscillatory (amplitude ``magnitude``, period ``tau``), for the AoA vane, the
sideslip vane and the airspeed (``airspeed_osc``; airspeed biases and drifts are the pitot kinds
``step`` and ``ramp``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: vane and airspeed fault kinds: {sensor}_{bias|drift|osc}
VANE_KINDS = ("aoa_bias", "aoa_drift", "aoa_osc", "ssa_bias", "ssa_drift", "ssa_osc", "airspeed_osc")


@dataclass(frozen=True)
class VaneSet:
    """Lateral aerodynamics and air-data boom of one airframe (class figures: light aircraft have
    C_Y,beta -0.3..-0.6 /rad (Roskam, Airplane Flight Dynamics, Cessna 172 / Piper Cherokee
    data), a weathercock (Dutch-roll) time scale of 0.4-1 s, air-data booms on a wing tip)."""

    c_y_beta: float = -0.40  #: side-force slope [1/rad]
    tau_weathercock: float = 0.6  #: [s]
    k_adverse: float = 0.08  #: yaw offset per bank change (adverse yaw) [-]
    x: float = 0.6  #: vane position ahead of the c.g. [m]
    y: float = 4.5  #: to the right of the c.g. [m] (wing-tip boom)
    z: float = 0.1  #: below the c.g. [m]
    c_up: float = 0.08  #: up-wash factor of the AoA vane
    c_si: float = 0.04  #: side-wash factor of the sideslip vane
    c_alpha0: float = 0.005  #: AoA vane alignment [rad]
    c_beta0: float = -0.003  #: sideslip vane alignment [rad]
    tau_vane: float = 0.04  #: first-order vane response [s]
    sigma_vane: float = math.radians(0.15)  #: white noise on each vane [rad]
    resolution: float = math.radians(0.088)  #: vane encoder step (12 bit over 360 deg) [rad]


AIRFRAME_VANES: dict[str, VaneSet] = {
    "trainer440": VaneSet(c_y_beta=-0.35, tau_weathercock=0.5, x=0.5, y=4.2, k_adverse=0.10),
    "highwing600": VaneSet(c_y_beta=-0.45, tau_weathercock=0.8, x=0.7, y=4.8, z=-0.9, k_adverse=0.12,
                           c_up=0.10),
    "trainer750": VaneSet(c_y_beta=-0.31, tau_weathercock=0.6, x=0.6, y=4.6, k_adverse=0.08),
    "tourer1030": VaneSet(c_y_beta=-0.50, tau_weathercock=0.45, x=0.8, y=4.9, k_adverse=0.06,
                          c_up=0.06, c_alpha0=-0.004, c_beta0=0.002),
}


def vane_angles(vs: VaneSet, alpha: float, beta: float, p: float, q: float, r: float,
                tas: float) -> tuple[float, float]:
    """(alpha, beta) at the vane position before its response: position error and alignment."""
    v = max(tas, 1.0)
    return ((1.0 + vs.c_up) * alpha + vs.c_alpha0 + (p * vs.y - q * vs.x) / v,
            (1.0 + vs.c_si) * beta + vs.c_beta0 + (r * vs.x - p * vs.z) / v)


def fault_offset(kind: str, magnitude: float, rate: float, period: float, x: float) -> float:
    """Additive fault of a ``VANE_KINDS`` kind ``x`` seconds after its onset."""
    if kind.endswith("_bias"):
        return magnitude
    if kind.endswith("_drift"):
        return math.copysign(min(abs(rate) * x, abs(magnitude)), magnitude)
    return magnitude * math.sin(2.0 * math.pi * x / period)


def quantise(x: float, step: float) -> float:
    return round(x / step) * step if step > 0 else x
