"""replay_logs/: what is there is what the MANIFEST says, small, reproducible, and passes check."""

from pathlib import Path

import pytest

from groundfdi.check import check_log
from groundfdi.sim import simulate, truth_path

LOGS = Path(__file__).resolve().parent.parent / "replay_logs"


def manifest() -> list[str]:
    lines = [ln.split("#")[0].strip() for ln in (LOGS / "MANIFEST").read_text().splitlines()]
    return [ln for ln in lines if ln]


def test_manifest_matches_the_folder_and_sizes():
    names = [n for n in manifest() if "." not in n]
    on_disk = sorted(p.name.removesuffix(".tlog") for p in LOGS.glob("*.tlog"))
    assert sorted(names) == on_disk
    onboard = [n for n in manifest() if "." in n]
    assert sorted(onboard) == sorted(p.name for p in LOGS.iterdir() if p.suffix in (".bin", ".ulg"))
    for n in onboard:
        assert (LOGS / n).stat().st_size <= 900_000, n
        assert truth_path(LOGS / n).is_file(), n
    assert sum((LOGS / n).stat().st_size for n in onboard) <= 4_000_000
    total = 0
    for n in names:
        size = (LOGS / f"{n}.tlog").stat().st_size
        assert size <= 2_000_000, n
        assert truth_path(LOGS / f"{n}.tlog").is_file(), n
        total += size
    assert total <= 23_000_000


@pytest.mark.parametrize("name", ["vireo_right_stuck_m6_level", "banshee_nominal", "banshee_leak",
                                  "banshee_step_ardupilot", "banshee_nominal_radio"])
def test_regenerated_bit_for_bit(tmp_path, name):
    log, truth = simulate(name, tmp_path / f"{name}.tlog")
    assert log.read_bytes() == (LOGS / f"{name}.tlog").read_bytes()
    assert truth.read_text() == truth_path(LOGS / f"{name}.tlog").read_text()


@pytest.mark.parametrize("file", ["vireo_left_stuck_turn.bin", "vireo_left_stuck_turn.ulg"])
def test_onboard_logs_are_their_tlog_rewritten_bit_for_bit(tmp_path, file):
    """``simulate NAME --out NAME.bin`` writes the scenario's tlog bytes as an onboard log; the kept
    tlog is bit for bit the simulator's, so rewriting it must give the kept onboard log."""
    import json

    from groundfdi.sim.onboard_logs import onboard_span, tlog_to_onboard

    kind = {".bin": "dataflash", ".ulg": "ulog"}[Path(file).suffix]
    until = onboard_span(json.loads(truth_path(LOGS / file).read_text())["faults"])
    out = tlog_to_onboard(LOGS / file.replace(Path(file).suffix, ".tlog"), tmp_path / file, kind, 3, "IAS",
                          until_s=until)
    assert out.read_bytes() == (LOGS / file).read_bytes()


@pytest.mark.parametrize("name", ["banshee_nominal", "banshee_step", "banshee_gradual_clog", "airdata_table2",
                                  "vireo_left_stuck_turn"])
def test_replay_log_passes_check(name):
    res = check_log(LOGS / f"{name}.tlog")
    assert res.passed, (res.error, [(f.name, f.detected) for f in res.faults], res.false_alarms)
