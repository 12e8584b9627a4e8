"""The operator's view of the elevons pipeline: alarms after the alarm manager's hysteresis.

On this turn point (seed 205) the left-stuck model is briefly selected before the right one
(docs/elevons.md, "Isolation"); the 1.5 s raise hysteresis of configs/vireo.toml must keep that
off the operator's alarm list while the right-stuck alarm still comes within t_det = 9 s.
"""

import pytest

from groundfdi.replay import replay
from groundfdi.sim import simulate


@pytest.mark.parametrize("seed", [205, 3])
def test_turn_point_alarms_the_right_elevon_only(tmp_path, seed):
    log, _ = simulate("vireo_right_stuck_m7_turn" if seed == 205 else "vireo_right_stuck_m5_turn",
                      tmp_path / "turn.tlog", seed)
    import json

    truth = json.loads(log.with_name("turn.truth.json").read_text())["faults"][0]
    res = replay(log, airframe="vireo")
    raised = [e for e in res.events if e["state"] == "raised" and e["pipeline"] == "elevons"
              and e["fault"].endswith("_elevon_stuck")]
    assert raised, "no stuck-elevon alarm"
    assert {e["fault"] for e in raised} == {"right_elevon_stuck"}
    delay = raised[0]["t"] - truth["t_start"]
    assert 0.0 <= delay <= 9.0
    assert abs(raised[0]["estimate"]["position_deg"] - truth["magnitude"]) < 4.0
