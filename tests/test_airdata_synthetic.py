"""The airdata pipeline's synthetic angles end to end on the light-aircraft simulator with vanes
(seeded, short): `calibrate` fits them on a fault-free flight, and an AoA drift that the ATS-UKF
alone follows as if it were flight (docs/airdata.md) is raised while it grows, as an AoA fault."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from groundfdi.calibrate import calibrator
from groundfdi.profile import load_profile
from groundfdi.profile.edit import set_values
from groundfdi.replay import replay
from groundfdi.sim import lightplane as lp
from groundfdi.telemetry.encode import MavEmitter, TlogWriter

ROOT = Path(__file__).resolve().parent.parent
PROFILE = ROOT / "benchmarks" / "airdata_field" / "profiles" / "trainer750.toml"
ONSET, DRIFT_END = 150.0, 160.0


def write_flight(path: Path, seed: int, faults: tuple[lp.Fault, ...] = (), duration_s: float = 200.0) -> Path:
    fl = dataclasses.replace(lp.seeded_flight("trainer750", seed, duration_s, faults), vanes=True,
                             telemetry_hz=25, turbulence="very_light")
    rec = lp.run(fl)
    with path.open("wb") as fh:
        lp.emit(rec, MavEmitter(TlogWriter(fh), sysid=fl.sysid, compid=1))
    return path


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    d = tmp_path_factory.mktemp("synthetic")
    start = set_values(PROFILE, d / "start.toml", {"pipelines.airdata.adapt_thresholds": True,
                                                   "pipelines.airdata.synthetic_angles": True}, "test")
    log = write_flight(d / "free.tlog", seed=201)
    out = d / "calibrated.toml"
    report = calibrator("airdata")([log], start, out, 0.01)
    return out, report


def test_calibrate_fits_the_models_and_reports_them(calibrated: tuple[Path, str]) -> None:
    out, report = calibrated
    p = load_profile(out).pipelines["airdata"]
    assert p.synthetic_angles and len(p.synthetic_coef) == 15 and len(p.synthetic_envelope) == 4
    # the lift slope at the middle of the fitted range, a_1 + 2 a_4 x = (1 + up-wash) m / (S C_La):
    # 750 kg, 14.9 m^2, C_La of a light wing 4.5-5.5
    x_mid = 0.5 * (p.synthetic_envelope[0] + p.synthetic_envelope[1])
    assert 8.0 < p.synthetic_coef[1] + 2.0 * p.synthetic_coef[4] * x_mid < 14.0
    # above the fit's own noise (0.1 deg) and below Table 2's 2 deg AoA bias (1.2 deg on this flight)
    assert 0.002 < p.synthetic_threshold[0] < 0.035
    assert "synthetic lift model" in report and "synthetic alpha threshold" in report


def test_aoa_drift_raised_while_it_grows(calibrated: tuple[Path, str], tmp_path: Path) -> None:
    out, _ = calibrated
    drift = lp.Fault("aoa_drift", ONSET, 0.1, rate=0.01, t_end=DRIFT_END)
    log = write_flight(tmp_path / "drift.tlog", seed=202, faults=(drift,), duration_s=175.0)
    res = replay(str(log), airframe=str(out))
    raised = [e for e in res.events if e["pipeline"] == "airdata" and e["state"] == "raised"]
    assert raised, "no air-data alarm"
    first = raised[0]  # "t": seconds since the log's first record, the simulator's time
    assert first["fault"] == "aoa_sensor", first
    assert ONSET <= first["t"] <= DRIFT_END, first
    assert "from the lift and the flight path" in first["message"]
