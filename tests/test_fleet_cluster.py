"""``groundfdi fleet`` on a real cluster: a ``dask scheduler`` and a ``dask worker`` (two worker
processes under their nannies) started as processes on loopback, reached with ``--scheduler``;
and a log that kills every worker it is given to (``allowed-failures`` 1 in the scheduler's dask
config: two attempts, two dead workers, then ``KilledWorker``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from flightgen import Flight, write_flight  # noqa: E402

from groundfdi.cli import main  # noqa: E402
from groundfdi.fleet import store  # noqa: E402
from groundfdi.fleet.run import find_fleet_logs, run_checks  # noqa: E402
from groundfdi.fleet.tasks import TIMING_COLUMNS, check_task  # noqa: E402
from groundfdi.sim import TruthFault, write_truth  # noqa: E402

ROOT = Path(__file__).parent.parent
HEALTH = str(Path(__file__).parent / "data" / "engine_health_only.toml")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("cluster")
    frozen = TruthFault(1, "health", "airspeed_sensor", "frozen", 12.0, None, 0.0, "m/s", detect_within_s=10.0)
    write_truth(write_flight(d / "a_frozen.tlog", Flight(duration=25, freeze_airspeed_at=12.0, seed=1))
                .with_suffix(".truth.json"), [frozen])
    write_truth(write_flight(d / "b_killer.tlog", Flight(duration=15, seed=2)).with_suffix(".truth.json"), [])
    write_truth(write_flight(d / "c_ok.tlog", Flight(duration=15, sysids=(1, 2), seed=3)).with_suffix(".truth.json"),
                [])
    return d


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """The address of a scheduler process with two worker processes (one thread each)."""
    d = tmp_path_factory.mktemp("dask")
    sched_file = d / "scheduler.json"
    # the same code on client, scheduler and workers: the package and this file (its task wrappers)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")]),
           # the scheduler's dask config: a task is given to at most 2 workers, one task per worker at a time
           # (so a dying worker takes no innocent task down with it)
           "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1",
           "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0"}
    logs = [open(d / f"{n}.log", "w") for n in ("scheduler", "worker")]  # noqa: SIM115 (closed below)
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
                              env=env, stdout=logs[0], stderr=subprocess.STDOUT)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        addr = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nworkers", "2",
                                       "--nthreads", "1", "--no-dashboard", "--local-directory", str(d)],
                                      env=env, stdout=logs[1], stderr=subprocess.STDOUT))
        from distributed import Client

        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        yield addr
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs:
            f.close()


def _stable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def _serial(logs: list[Path]) -> list[dict]:
    return store.sort_rows(r for log in logs for r in check_task(str(log), HEALTH))


def test_fleet_check_on_a_scheduler_and_workers_started_as_processes(scheduler, corpus, tmp_path, capsys):
    logs = find_fleet_logs([corpus])
    out = tmp_path / "real.parquet"
    assert main(["fleet", "check", str(corpus), "--airframe", HEALTH, "--scheduler", scheduler,
                 "--out", str(out)]) == 0
    assert "tcp://" not in capsys.readouterr().err  # no connection trouble reported
    assert _stable(store.read_rows(out)) == _stable(_serial(logs))


def _kill_on_b(log: str, *args):
    """A log whose reader takes its process down, every time (no exception, no clean-up)."""
    if Path(log).stem == "b_killer":
        os._exit(3)
    return check_task(log, *args)


def test_a_log_that_kills_every_worker_is_one_error_row_and_the_run_goes_on(scheduler, corpus, tmp_path):
    from distributed import Client

    logs = find_fleet_logs([corpus])
    with Client(scheduler, timeout="30s") as client:
        rows = run_checks(client, logs, tmp_path / "kill.parquet", airframe=HEALTH, task=_kill_on_b)
    killer = str(corpus / "b_killer.tlog")
    bad = [r for r in rows if r["log"] == killer]
    assert len(bad) == 1 and bad[0]["sysid"] == -1 and not bad[0]["log_passed"]
    assert bad[0]["error"] == f"killed its worker 2 times: {killer}"
    # every other log once, as the serial check gives it
    assert _stable([r for r in rows if r["log"] != killer]) == _stable(_serial([x for x in logs if str(x) != killer]))
