"""The pitot-only tests in the pipeline on seeded light-aircraft flights (issue 11 item 2; tuning
seeds 5140 and 5144, never the held-out 1000+). The trainer440 profile of tests/data/lightplane
with the response and triangle thresholds its calibration gave (benchmarks/lightplane_eval.py on
calibration seeds 120-127: 39.506 and 1.25 m/s)."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundfdi.replay import replay
from groundfdi.sim import lightplane as lp

PROFILE = Path(__file__).parent / "data" / "lightplane" / "trainer440.calibrated.toml"


def _profile(tmp_path: Path) -> Path:
    text = PROFILE.read_text().replace("[pipelines.airspeed]\n", "[pipelines.airspeed]\nresponse_threshold = 39.506\n"
                                       "triangle_threshold = 1.25\n", 1)
    out = tmp_path / "trainer440.toml"
    out.write_text(text)
    return out


@pytest.mark.parametrize(("kind", "seed"), [("lag", 5140), ("frozen", 5144)])
def test_lag_and_frozen_pitot_are_the_pitot_with_the_imu_evidence(tmp_path, kind, seed):
    """A 20 s pneumatic lag / a reading frozen (noise on it) at 150 s: the pitot is isolated within
    60 s with "IMU" among the evidence and the lag estimated at 12-32 s (frozen: "frozen"); nothing is
    raised before the onset and no other fault."""
    fault = lp.Fault(kind, 150.0, 20.0 if kind == "lag" else 0.0, tau=20.0 if kind == "lag" else 0.0)
    log = tmp_path / f"{kind}.tlog"
    lp.write_flight(lp.seeded_flight("trainer440", seed, 230.0, (fault,)), log)
    raised = [e for e in replay(log, airframe=str(_profile(tmp_path))).events
              if e["state"] == "raised" and e["pipeline"] == "airspeed" and e["severity"] != "info"]
    assert raised and all(e["fault"] == "airspeed_sensor" for e in raised)
    first = raised[0]
    assert 150.0 <= first["t"] <= 210.0
    assert "IMU" in first["estimate"]["residuals"]
    lag = first["estimate"]["lag_s"]
    if kind == "lag":
        assert 12.0 <= lag <= 32.0
    else:
        assert lag == "frozen"
