import tomllib
from pathlib import Path

import pytest

from groundfdi.profile import PACKAGE_CONFIGS, load_monitor_config, load_profile
from groundfdi.profile.docs import profile_reference
from groundfdi.profile.edit import set_values

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", ["banshee", "citation", "vireo"])
def test_shipped_profiles_load(name):
    p = load_profile(name)
    assert p.name == name and p.run[0] == "health"
    assert Path(p.path).parent == PACKAGE_CONFIGS


def test_monitor_config_loads_and_maps_sysids():
    cfg = load_monitor_config(ROOT / "configs" / "monitor.toml")
    for entry in cfg.aircraft.values():
        assert load_profile(entry.profile).name
    prof, configured = cfg.profile_for(250)
    assert not configured and prof == cfg.default_profile


def test_profile_reference_is_generated_from_the_schema():
    text = profile_reference()
    assert "frozen_after_s" in text and "`[telemetry]`" in text
    committed = (ROOT / "docs" / "profile-reference.md").read_text()
    assert committed == text, "docs/profile-reference.md is stale: run groundfdi profile-docs --out ..."


def test_set_values_keeps_comments_and_adds_keys(tmp_path):
    src = tmp_path / "a.toml"
    src.write_text('# head\n[pipelines.health]\nfrozen_after_s = 4.0  # old\n\n[other]\nx = 1\n')
    out = set_values(src, tmp_path / "b.toml",
                     {"pipelines.health.frozen_after_s": 6.5, "pipelines.health.required": ["roll"],
                      "new.table.k": True}, note="calibrated")
    text = out.read_text()
    data = tomllib.loads(text)
    assert data["pipelines"]["health"] == {"frozen_after_s": 6.5, "required": ["roll"]}
    assert data["other"] == {"x": 1} and data["new"]["table"]["k"] is True
    assert text.startswith("# head") and "# calibrated" in text
