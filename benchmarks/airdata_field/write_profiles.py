"""Write the user-style air-data profiles of the airdata field evaluation
(benchmarks/airdata_field/profiles/*.toml), as an owner of a light aircraft with a wing-tip
air-data boom would fill them in: POH speeds, mass and dimensions; the noise levels from the
sensor datasheets (IMU after its vibration filter, AHRS attitude, vane encoder and airspeed
transducer); the [pipelines.airdata] logic and thresholds are the Citation profile's
(configs/citation.toml, Lu et al. 2016), to be calibrated with
`groundfdi calibrate --pipeline airdata` on the aircraft's own fault-free logs.

    python benchmarks/airdata_field/write_profiles.py
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from groundfdi.sim.lightplane_airframes import AIRFRAMES, LightAirframe  # noqa: E402
from groundfdi.sim.lightplane_vanes import AIRFRAME_VANES  # noqa: E402

OUT = Path(__file__).resolve().parent / "profiles"

HEAD = """\
# {desc}, wing-tip air-data boom (AoA and sideslip vanes)
# A user-style profile for the airdata field evaluation (benchmarks/airdata_field_eval.py),
# written by benchmarks/airdata_field/write_profiles.py: airframe figures from the POH, sensor
# noise from the datasheets; the airdata logic and thresholds start from configs/citation.toml
# and `groundfdi calibrate --pipeline airdata` refits the thresholds.

[airframe]
name = "{name}"
description = "{desc}, air-data boom"
mass = {mass:g}          # kg, flight mass (POH weight and balance, pilot + fuel)
wing_area = {S:g}     # m^2, reference wing area (POH dimensions)
wingspan = {b:g}      # m (POH dimensions)
stall_speed = {vs:g}  # m/s, POH stall speed flaps up at this mass (CAS)
cruise_speed = {vc:g} # m/s, the pattern cruise IAS the autopilot flies
max_speed = {vne:g}   # m/s, POH V_NE (IAS)

[telemetry]
airspeed_kind = "IAS"

[pipelines]
run = ["health", "airdata"]

[pipelines.airdata]
# sensor noise from the datasheets (per 50 Hz sample): IMU specific force after the onboard
# vibration filter 0.25 m/s^2, gyro 0.006 rad/s, airspeed transducer 0.25 m/s, vane encoder
# and vane buffeting 0.15 deg, AHRS attitude 0.3 deg
sigma_accel = 0.25
sigma_gyro = 0.006
sigma_airspeed = 0.25
sigma_vane = 0.0026
sigma_attitude = 0.0052
# the air-data boom on the right wing tip, {bx:g} m ahead of, {by:g} m right of and {bz:g} m below the
# c.g. (measured by the owner): the vane model (68)-(70) with the wing-tip term y_alpha, in the
# paper's convention (the c.g. seen from the vane); up-wash, side-wash and alignment unknown (0)
measurement_model = "vane"
x_alpha = {xa:g}
x_beta = {xa:g}
z_beta = {zb:g}
y_alpha = {ya:g}
"""

#: keys of configs/citation.toml's [pipelines.airdata] that the head above sets itself
OWN = {"sigma_accel", "sigma_gyro", "sigma_airspeed", "sigma_vane", "sigma_attitude", "measurement_model"}


def citation_logic() -> str:
    """The Citation profile's [pipelines.airdata] table without the keys set above (comments kept)."""
    text = (ROOT / "configs" / "citation.toml").read_text()
    body = text.split("[pipelines.airdata]\n", 1)[1]
    out = []
    for line in body.splitlines():
        m = re.match(r"\s*([a-z_0-9]+)\s*=", line)
        if m and m.group(1) in OWN:
            continue
        if line.startswith("# noise levels") or line.startswith("measurement_model"):
            continue
        out.append(line)
    return "# from configs/citation.toml:\n" + "\n".join(out).strip() + "\n"


def profile(af: LightAirframe) -> str:
    v = AIRFRAME_VANES[af.name]  # only the boom's position: what an owner can measure
    return HEAD.format(desc=af.description, name=af.name, mass=af.mass, S=af.wing_area, b=af.wingspan,
                       vs=af.v_stall, vc=af.v_cruise, vne=af.v_ne, bx=v.x, by=v.y, bz=v.z, xa=-v.x, zb=-v.z,
                       ya=-v.y) + citation_logic()


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for af in AIRFRAMES.values():
        (OUT / f"{af.name}.toml").write_text(profile(af))
        print(OUT / f"{af.name}.toml")


if __name__ == "__main__":
    main()
