"""Parameters of the ``elevons`` pipeline (``[pipelines.elevons]``): the MMAE (method C) and the
parity baseline (method A) of Venkataraman et al., their alarm policy, and the MMAE's settings
built from them (``ElevonsParams.mmae_settings``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..alarms import AlarmPolicy
from ..methods.mmae import MMAESettings
from ..schema import param
from ..units import DEG2RAD

PAPER = "Venkataraman et al."


def _matrix(name: str, v: list[list[float]], rows: int, cols: int) -> None:
    if len(v) != rows or any(len(row) != cols for row in v):
        raise ValueError(f"{name}: a {rows}x{cols} matrix (array of {rows} arrays of {cols})")


@dataclass
class ElevonsParams:
    """Stuck-elevon diagnosis: MMAE (method C) and parity baseline (method A) of
    Venkataraman et al. Angles in the tuning keys are in degrees as in the paper;
    the model matrices are SI (radians)."""

    a_lat: list[list[float]] = param(doc="A_lat of the lateral model (16), x = [v, p, r, phi]",
                                     source=PAPER + " (16)")
    b_lat: list[float] = param(doc="B_lat of (16), input the virtual aileron "
                               "delta_a = (delta_r - delta_l)/2 [SI per rad]", source=PAPER + " (16)")
    aileron_trim_deg: float = param(0.0, doc="virtual-aileron command of the wings-level trim "
                                    "(subtracted before method A's open-loop model)", units="deg")
    actuator_zeta: float = param(0.77, doc="elevon actuator damping zeta_a of G_a", lo=0.0,
                                 source=PAPER + " 2.1")
    actuator_omega: float = param(62.8, doc="elevon actuator natural frequency omega_a of G_a",
                                  units="rad/s", lo=0.0, source=PAPER + " 2.1")
    delay_s: float = param(0.05, doc="closed-loop delay tau_f (delay states n_d = floor(tau_f/dt))",
                           units="s", lo=0.0, source=PAPER + " 2.1")
    q_plant_std: list[float] = param([0.7, 2.0, 2.0, 2.0], doc="process noise std per sample on "
                                     "[v, p, r, phi] (Q_N, Q_F diagonals) [m/s, deg/s, deg/s, deg]",
                                     source=PAPER + " 3.3.2")
    q_stuck: float = param(1e-6, doc="random-walk variance per sample of the stuck state (Q_F)",
                           units="rad^2", lo=0.0, source=PAPER + " 3.3.2")
    r_std_deg: list[float] = param([0.2, 0.2], doc="measurement noise std (R) of [r, phi] "
                                   "[deg/s, deg]", source=PAPER + " 3.3.2")
    p_alignment: str = param("delay", doc="roll-rate residual against the p prediction delayed by "
                             "the delay states (delay) or the paper's one-step prediction (one_step)",
                             choices=("delay", "one_step"))
    bessel_order: int = param(5, doc="order of the MMAE residual Bessel filters", lo=1, hi=10,
                              source=PAPER + " 3.3.2")
    bessel_cutoff: float = param(5.0, doc="bandwidth (-3 dB) of the MMAE residual Bessel filters",
                                 units="rad/s", lo=0.0, source=PAPER + " 3.3.2")
    res_weights: list[float] = param([1.0, 0.0, 36.0], doc="diagonal of W in RES (13) over the "
                                     "[p, r, phi] residuals in degrees", source=PAPER + " (13)")
    gate: float = param(0.08, doc="RES gate of the evaluator (14)", units="deg^2", lo=0.0,
                        source=PAPER + " 3.3.2")
    gate_min_filters: int = param(2, doc="the evaluator updates when at least this many RES are "
                                  "above the gate", lo=1, hi=3, source=PAPER + " 3.3.2")
    gain: float = param(0.04, doc="exponent gain g of exp(-g RES) in (14)", units="1/deg^2", lo=0.0,
                        source=PAPER + " (14)")
    floor: float = param(0.01, doc="lower limit of every model probability", lo=0.0, hi=0.3,
                         source=PAPER + " 3.3.2")
    priors: list[float] = param([0.98, 0.01, 0.01], doc="initial probabilities [nominal, left, "
                                "right]", source=PAPER + " 3.3.2")
    select_probability: float = param(0.5, doc="a stuck model above this probability is selected; "
                                      "p_left + p_right above it: an elevon is stuck", lo=0.0, hi=1.0,
                                      source=PAPER + " 3.3.2")
    side_ratio: float = param(4.0, doc="a side is named only when its stuck model is selected and this "
                              "many times the other side's; before, the warning elevon_stuck", lo=1.0,
                              source="held-out tuning flights, docs/elevons.md")
    level_reference: float = param(0.0, doc="residual level (low-passed smallest RES) above which g "
                                   "of (14) shrinks in proportion; 0 = fixed g", units="deg^2", lo=0.0)
    level_time_s: float = param(20.0, doc="time constant of the residual level", units="s", lo=0.0)
    level_start: float = param(40.0, doc="residual level assumed at a (re)start, until measured",
                               units="deg^2", lo=0.0)
    gain_reference_hz: float = param(0.0, doc="sample rate at which gain holds; elsewhere g scales "
                                     "with the sample interval (same evidence per second); 0 = per "
                                     "sample as the paper", units="Hz", lo=0.0)
    parity: bool = param(True, doc="run method A beside the MMAE")
    parity_bessel_order: int = param(5, doc="order of method A's residual filter R_A", lo=1, hi=10,
                                     source=PAPER + " 3.1")
    parity_bessel_cutoff: float = param(2.0, doc="bandwidth of R_A", units="rad/s", lo=0.0,
                                        source=PAPER + " 3.1")
    parity_threshold: float = param(12.5, doc="method A threshold T_A on |e_p|", units="deg/s",
                                    lo=0.0, source=PAPER + " 3.1")
    position_limits_deg: list[float] = param([-30.0, 20.0], doc="elevon position limits "
                                             "[min, max] in method A's actuator model", units="deg",
                                             source=PAPER + " 2.1")
    rate_limit_deg_s: float = param(338.0, doc="elevon rate limit in method A's actuator model",
                                    units="deg/s", lo=0.0, source=PAPER + " 3.1")
    rate_samples: int = param(46, doc="ATTITUDE intervals whose median sets the design rate",
                              lo=3)
    rate_tolerance: float = param(0.2, doc="relative change of the running sample interval that "
                                  "rebuilds the filters", lo=0.01)
    max_gap_s: float = param(0.5, doc="ATTITUDE gap after which the filters restart", units="s",
                             lo=0.01)
    alarm: AlarmPolicy = param(AlarmPolicy(raise_s=1.5, clear_s=5.0),
                               doc="alarm policy: a stuck model stays selected raise_s before the operator alarm, "
                                   "deselected clear_s before it clears")
    max_command_age_s: float = param(0.5, doc="elevon commands older than this make the pipeline "
                                     "stale", units="s", lo=0.01)
    warmup_s: float = param(1.0, doc="after a (re)start: filters run, no probability update, no "
                            "verdicts", units="s", lo=0.0)

    def validate(self) -> None:
        _matrix("a_lat", self.a_lat, 4, 4)
        if len(self.b_lat) != 4:
            raise ValueError("b_lat: 4 values")
        for name, n in (("q_plant_std", 4), ("r_std_deg", 2), ("res_weights", 3), ("priors", 3),
                        ("position_limits_deg", 2)):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name}: {n} values")
        if abs(sum(self.priors) - 1.0) > 1e-6 or min(self.priors) <= 0.0:
            raise ValueError("priors: positive and summing to 1")
        if min(self.priors) < self.floor:
            raise ValueError("priors: none below the floor")
        lo, hi = self.position_limits_deg
        if not lo < hi:
            raise ValueError("position_limits_deg: [min, max] with min < max")

    def settings(self) -> MMAESettings:
        """The MMAE's numbers in its units (SI for the filters)."""
        qs = self.q_plant_std
        return MMAESettings(
            q_plant=[qs[0] ** 2, (qs[1] * DEG2RAD) ** 2, (qs[2] * DEG2RAD) ** 2, (qs[3] * DEG2RAD) ** 2],
            q_stuck=self.q_stuck,
            r_meas=[(s * DEG2RAD) ** 2 for s in self.r_std_deg],
            delay=self.delay_s,
            actuator_zeta=self.actuator_zeta,
            actuator_omega=self.actuator_omega,
            bessel_order=self.bessel_order,
            bessel_cutoff=self.bessel_cutoff,
            weights=list(self.res_weights),
            gate=self.gate,
            gain=self.gain,
            min_above=self.gate_min_filters,
            floor=self.floor,
            priors=list(self.priors),
            p_alignment=self.p_alignment,
            level_reference=self.level_reference,
            level_time=self.level_time_s,
            level_start=self.level_start,
            gain_reference_hz=self.gain_reference_hz,
        )
