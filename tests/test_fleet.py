"""``groundfdi fleet`` on a LocalCluster of two process workers and a small seeded corpus: the
same rows as the serial ``check``, a worker killed mid-task, a crashing log, ``--resume``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

import cloudpickle  # noqa: E402  (after the skips: a part of distributed)
from flightgen import Flight, write_flight  # noqa: E402

from groundfdi.check import check_log, check_replay  # noqa: E402
from groundfdi.cli import main  # noqa: E402
from groundfdi.fleet import store  # noqa: E402
from groundfdi.fleet.engine import close_client, open_client  # noqa: E402
from groundfdi.fleet.run import find_fleet_logs, run_checks  # noqa: E402
from groundfdi.fleet.tasks import TIMING_COLUMNS, check_task, log_rows  # noqa: E402
from groundfdi.sim import TruthFault, write_truth  # noqa: E402

HEALTH = str(Path(__file__).parent / "data" / "engine_health_only.toml")
# the task wrappers below are sent to the workers by value (the workers cannot import this file)
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def _frozen(t0: float, within: float = 10.0) -> TruthFault:
    return TruthFault(1, "health", "airspeed_sensor", "frozen", t0, None, 0.0, "m/s", detect_within_s=within)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    """Seven short logs: detected faults, a fault-free pair of aircraft, a false alarm (a fault the
    truth does not list), a log without truth, a file that is no log."""
    d = tmp_path_factory.mktemp("fleet")
    specs = {
        "a_frozen": (Flight(duration=35, freeze_airspeed_at=15.0, seed=1), [_frozen(15.0)]),
        "b_ok": (Flight(duration=25, seed=2), []),
        "c_two_ok": (Flight(duration=25, sysids=(1, 2), seed=3), []),
        "d_false": (Flight(duration=25, freeze_airspeed_at=10.0, seed=4), []),
        "e_frozen_late": (Flight(duration=40, freeze_airspeed_at=25.0, seed=5), [_frozen(25.0)]),
    }
    for name, (flight, faults) in specs.items():
        write_truth(write_flight(d / f"{name}.tlog", flight).with_suffix(".truth.json"), faults)
    (d / "sub").mkdir()
    write_flight(d / "sub" / "f_no_truth.tlog", Flight(duration=20, seed=6))
    (d / "g_garbage.tlog").write_bytes(b"not a log at all\n" * 50)
    write_truth(d / "g_garbage.truth.json", [])
    return d


@pytest.fixture(scope="module")
def client():
    c = open_client(workers=2)
    yield c
    close_client(c)


@pytest.fixture(scope="module")
def serial_rows(corpus) -> list[dict]:
    """The rows of every log computed in this process, one log after another."""
    rows = [r for log in find_fleet_logs([corpus]) for r in check_task(str(log), HEALTH)]
    return store.sort_rows(rows)


def _stable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def test_the_corpus_has_what_the_tests_need(serial_rows):
    by_log = {Path(r["log"]).stem: r for r in serial_rows}
    assert by_log["a_frozen"]["detected"] == 1 and by_log["d_false"]["false_alarms"] == 1
    assert not by_log["f_no_truth"]["has_truth"] and by_log["f_no_truth"]["log_passed"]
    assert by_log["g_garbage"]["sysid"] == -1 and "no MAVLink records" in by_log["g_garbage"]["error"]
    assert sorted(r["sysid"] for r in serial_rows if Path(r["log"]).stem == "c_two_ok") == [1, 2]


def test_fleet_rows_are_the_serial_rows_and_check_verdicts(client, corpus, serial_rows, tmp_path):
    out = tmp_path / "fleet.parquet"
    rows = run_checks(client, find_fleet_logs([corpus]), out, airframe=HEALTH)
    assert _stable(rows) == _stable(serial_rows)
    assert _stable(store.read_rows(out)) == _stable(rows)
    for r in rows:
        if r["has_truth"]:  # what groundfdi check says of the same log
            res = check_log(Path(r["log"]), airframe=HEALTH)
            assert r["log_passed"] == res.passed and r["error"] == res.error


def _kill_once(log: str, *args):
    """Kills its worker process (mid-task, no clean-up) the first time it meets a_frozen."""
    marker = Path(log).with_name("killed.marker")
    if Path(log).stem == "a_frozen" and not marker.exists():
        marker.touch()
        os._exit(1)
    return check_task(log, *args)


def test_a_killed_worker_loses_no_log_and_counts_none_twice(client, corpus, serial_rows, tmp_path):
    rows = run_checks(client, find_fleet_logs([corpus]), tmp_path / "k.parquet", airframe=HEALTH, task=_kill_once)
    assert (corpus / "killed.marker").exists()  # the worker did die on it
    assert _stable(rows) == _stable(serial_rows)


def _raise_on_b(log: str, *args):
    if Path(log).stem == "b_ok":
        raise RuntimeError("decoder blew up on purpose")
    return check_task(log, *args)


def test_a_crashing_log_is_an_error_row_and_the_run_goes_on(client, corpus, serial_rows, tmp_path):
    rows = run_checks(client, find_fleet_logs([corpus]), tmp_path / "e.parquet", airframe=HEALTH, task=_raise_on_b)
    bad = [r for r in rows if Path(r["log"]).stem == "b_ok"]
    assert len(bad) == 1 and bad[0]["sysid"] == -1 and not bad[0]["log_passed"]
    assert bad[0]["error"] == "RuntimeError: decoder blew up on purpose"
    others = [r for r in serial_rows if Path(r["log"]).stem != "b_ok"]
    assert _stable([r for r in rows if Path(r["log"]).stem != "b_ok"]) == _stable(others)


def test_resume_skips_the_logs_already_in_the_output(client, corpus, serial_rows, tmp_path):
    logs = find_fleet_logs([corpus])
    out = tmp_path / "r.parquet"
    run_checks(client, logs[:3], out, airframe=HEALTH)
    # a resumed run that re-ran one of the first three would turn it into an error row
    rows = run_checks(client, logs, out, airframe=HEALTH, resume=True, task=_raise_on_first_three(logs))
    assert _stable(rows) == _stable(serial_rows)
    assert _stable(store.read_rows(out)) == _stable(serial_rows)


def _raise_on_first_three(logs: list[Path]):
    done = {str(x) for x in logs[:3]}

    def task(log: str, *args):
        if log in done:
            raise RuntimeError(f"{log} ran again")
        return check_task(log, *args)

    return task


def test_cli_on_a_scheduler_exits_1_on_a_failed_log_and_0_when_all_pass(client, corpus, tmp_path):
    addr = client.scheduler.address
    out = tmp_path / "cli.parquet"
    assert main(["fleet", "check", str(corpus), "--airframe", HEALTH, "--scheduler", addr, "--out", str(out)]) == 1
    passing = [str(corpus / f"{n}.tlog") for n in ("a_frozen", "b_ok", "c_two_ok")]
    assert main(["fleet", "check", *passing, "--airframe", HEALTH, "--scheduler", addr, "--out", str(out)]) == 0
    assert {Path(r["log"]).stem for r in store.read_rows(out)} == {"a_frozen", "b_ok", "c_two_ok"}


def test_a_bad_airframe_is_a_usage_error_before_any_cluster(corpus, tmp_path):
    assert main(["fleet", "check", str(corpus), "--airframe", str(tmp_path / "nope.toml")]) == 2


def test_rows_of_a_log_are_what_check_replay_gives(corpus):
    log = corpus / "a_frozen.tlog"
    res, report = check_replay(log, airframe=HEALTH)
    (row,) = log_rows(res, report)
    assert row["detected"] == 1 and row["missed"] == 0 and row["airframe"] == "engine-test"
    assert '"state":"raised"' in row["alarms"] and '"state":"cleared"' not in row["alarms"]


def test_monitor_and_replay_do_not_import_dask_or_pyarrow():
    code = ("import sys, groundfdi.monitor, groundfdi.monitor.cli, groundfdi.replay, groundfdi.check, groundfdi.cli; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed', 'pyarrow')))")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parent.parent)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "[]"


def test_sweep_scores_each_variant_and_draws_its_point(client, corpus, tmp_path):
    from groundfdi.fleet.sweep import score

    out, png = tmp_path / "s.parquet", tmp_path / "s.png"
    args = ["fleet", "sweep", str(corpus), "--airframe", HEALTH, "--scheduler", client.scheduler.address,
            "--set", "pipelines.health.frozen_after_s=2,8", "--out", str(out), "--plot", str(png)]
    assert main(args) == 0
    rows = store.read_rows(out)
    assert {r["variant"] for r in rows} == {"health.frozen_after_s=2", "health.frozen_after_s=8"}  # as given
    fast, slow = score(rows, ["health.frozen_after_s=2", "health.frozen_after_s=8"])
    assert fast["faults"] == slow["faults"] == 2 and fast["detection_rate"] == slow["detection_rate"] == 1.0
    # the frozen pitot is flagged frozen_after_s after its last change: 6 s later (one 25 Hz sample of slack)
    assert abs(slow["delay_median_s"] - fast["delay_median_s"] - 6.0) < 0.1
    assert fast["false_alarms"] == slow["false_alarms"] == 1  # d_false's frozen pitot, listed in no truth
    assert fast["false_per_hour"] == pytest.approx(1 / fast["hours"])
    assert png.stat().st_size > 10_000


def test_sweep_arguments_are_checked_before_any_task(corpus, tmp_path):
    from groundfdi.fleet.sweep import grid, parse_sets

    assert list(grid(parse_sets(["pipelines.a.x=1,2", "pipelines.b.y=true"]))) == ["a.x=1 b.y=true",
                                                                                     "a.x=2 b.y=true"]
    with pytest.raises(ValueError, match="not a TOML value"):
        parse_sets(["pipelines.a.x=1,abc"])
    base = ["fleet", "sweep", str(corpus), "--airframe", HEALTH, "--out", str(tmp_path / "x.parquet")]
    assert main([*base, "--set", "pipelines.airspeed.level_k=1.4"]) == 2  # the profile runs no airspeed
    assert main([*base, "--set", "pipelines.health.no_such_key=1"]) == 2


def test_fleet_calibrate_is_calibrate(client, tmp_path, capsys):
    """The airdata calibration map-reduced on the workers writes and prints what ``calibrate``
    does, on two logs of different lengths (the first 20 % and 10 % of a fault-free log;
    tests/test_golden.py holds ``calibrate`` on it whole)."""
    root = Path(__file__).parent.parent
    data = (root / "replay_logs" / "airdata_nominal.tlog").read_bytes()
    logs = [tmp_path / "airdata_20.tlog", tmp_path / "airdata_10.tlog"]
    logs[0].write_bytes(data[: len(data) // 5])
    logs[1].write_bytes(data[: len(data) // 10])
    paths = [str(x) for x in logs]
    profile = str(root / "configs" / "citation.toml")
    serial, fleet = tmp_path / "serial.toml", tmp_path / "fleet.toml"
    assert main(["calibrate", "--pipeline", "airdata", "--profile", profile, *paths, "--out", str(serial)]) == 0
    want = capsys.readouterr().out
    assert main(["fleet", "calibrate", "--pipeline", "airdata", "--profile", profile, *paths, "--out", str(fleet),
                 "--scheduler", client.scheduler.address]) == 0
    got = capsys.readouterr().out
    assert fleet.read_text() == serial.read_text() != Path(profile).read_text()
    report = [ln for ln in got.splitlines() if ln.startswith(("airdata:", "  V ", "  alpha", "  beta"))]
    assert len(report) == 4 and all(" ".join(ln.split()) in " ".join(want.split()) for ln in report)


def test_a_variant_sets_its_keys_where_the_pipeline_runs_and_keeps_the_path():
    from groundfdi.profile import ProfileError, load_profile
    from groundfdi.profile.edit import load_variant

    base = load_profile("banshee")
    v = load_variant("banshee", {"pipelines.airspeed.level_k": 1.4, "pipelines.elevons.window": 3})
    assert v.pipelines["airspeed"].level_k == 1.4 != base.pipelines["airspeed"].level_k
    assert v.path == base.path and "elevons" not in v.run
    assert load_variant("vireo", {"pipelines.airspeed.level_k": 1.4}) == load_profile("vireo")
    with pytest.raises(ProfileError):
        load_variant("banshee", {"pipelines.airspeed.level_k": -1.0})


def test_airspeed_fits_on_the_workers_are_the_fits_in_process(client):
    """Every pooled fit of the airspeed calibration (AR, Weibull tails, joint level, level test,
    guards, reset ellipse) from flights kept on the workers equals the fit from flights kept in
    this process, bit for bit (seeded stand-in flights: no replay, so the test is short)."""
    from synthetic_flights import synthetic_flight

    from groundfdi.calibrate import serial_map
    from groundfdi.calibrate.airspeed_fits import calibrate_runs
    from groundfdi.fleet.engine import cluster_mapper
    from groundfdi.profile import load_profile

    base = load_profile("banshee").pipelines["airspeed"]
    specs = [(1, 2_600), (2, 4_000), (3, 3_000)]
    local = calibrate_runs(serial_map, lambda prm, first: [synthetic_flight(*a) for a in specs], base, 0.01)
    corpus = cluster_mapper(client)
    fleet = calibrate_runs(corpus, lambda prm, first: corpus.keep(synthetic_flight, specs), base, 0.01)
    assert fleet.values == local.values and fleet.report == local.report
    assert fleet.per_flight == local.per_flight
