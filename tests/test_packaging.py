"""The profiles ship with the package: a wheel carries configs/*.toml as groundfdi/configs/ and an
installed copy finds them from any working directory (issue 13)."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from groundfdi.profile import load_profile, packaged_configs

ROOT = Path(__file__).resolve().parent.parent


def test_packaged_configs_hold_the_repository_profiles():
    shipped = {p.name for p in packaged_configs().glob("*.toml")}
    assert shipped == {p.name for p in (ROOT / "configs").glob("*.toml")}
    assert "banshee.toml" in shipped


def test_a_profile_name_resolves_outside_the_repository(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no ./configs here: the packaged profiles answer
    assert Path(load_profile("banshee").path) == packaged_configs() / "banshee.toml"


def test_the_wheel_ships_the_profiles_and_replays_outside_the_repo(tmp_path):
    """Build the wheel, pip-install it into a fresh venv outside the repository and run its
    `groundfdi` script on a shipped log with a shipped profile, from a directory with no configs/.
    The dependencies (numpy, scipy, pymavlink, ...) come from this environment through a path
    entry, so no index is needed; the package itself is only the wheel's."""
    import sysconfig
    import venv

    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "w"), str(ROOT)],
        capture_output=True, text=True, timeout=180,
    )
    if build.returncode != 0:
        pytest.skip(f"cannot build a wheel here (no build backend or index): {build.stderr.strip()[-200:]}")
    (whl,) = (tmp_path / "w").glob("groundfdi-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    assert {"groundfdi/configs/banshee.toml", "groundfdi/configs/monitor.toml"} <= set(names)
    fresh = tmp_path / "fresh"
    venv.create(fresh, with_pip=False)
    py = fresh / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # dependencies from here; a plain path entry does not run this environment's editable-install hook
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    inst = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
                           "-q", str(whl)], capture_output=True, text=True, timeout=180)
    if inst.returncode != 0 and "no such option: --python" in inst.stderr:
        pytest.skip("pip too old for --python")
    assert inst.returncode == 0, inst.stderr
    run = tmp_path / "elsewhere"
    run.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = "import groundfdi, groundfdi.profile as p; print(groundfdi.__file__); print(p.load_profile('banshee').path)"
    where = subprocess.run([str(py), "-c", code], cwd=run, env=env, capture_output=True, text=True)
    assert where.returncode == 0, where.stderr
    pkg, prof = where.stdout.split()
    assert Path(pkg).is_relative_to(site) and Path(prof) == site / "groundfdi" / "configs" / "banshee.toml"
    replay = subprocess.run(
        [str(fresh / "bin" / "groundfdi"), "replay", str(ROOT / "replay_logs" / "banshee_nominal.tlog"),
         "--airframe", "banshee", "-q"],
        cwd=run, env=env, capture_output=True, text=True, timeout=120,
    )
    assert replay.returncode == 0, replay.stderr
    assert "1 aircraft, 0 alarms" in replay.stderr
