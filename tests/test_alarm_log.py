"""The monitor's alarm log: a record is on disk before any sink sees it; fsyncs run off the loop
and cover records written while one runs; a closed or failing descriptor never stops alarms."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

from groundfdi.events import Event
from groundfdi.monitor.alarm_log import DurableAlarmLog, _fsync_quiet
from groundfdi.profile import MonitorConfig
from groundfdi.sinks import read_jsonl


def _event(i: int) -> Event:
    return Event(t=float(i), time_boot_s=float(i), sysid=1, pipeline="airspeed", fault="pitot", sensor="airspeed",
                 state="raised", severity="critical", message=f"m{i}")


def test_every_record_is_in_the_file_before_a_sink_is_shown_it(tmp_path: Path) -> None:
    from groundfdi.monitor.daemon import Monitor

    path = tmp_path / "a.jsonl"
    seen_in_file: list[int] = []
    mon = Monitor(MonitorConfig(), [], [], path, fsync=True,
                  sinks=[lambda ev: seen_in_file.append(len(read_jsonl(path)))])

    async def main() -> None:
        for i in range(5):
            mon.emit([_event(i)])
            await asyncio.sleep(0)
        await asyncio.sleep(0.2)  # the fsync thread finishes
        await mon.stop()

    asyncio.run(main())
    assert seen_in_file == [1, 2, 3, 4, 5]
    recs = read_jsonl(path)
    assert [r["message"] for r in recs] == [f"m{i}" for i in range(5)] and all("unix" in r for r in recs)


def test_fsyncs_run_in_a_thread_and_cover_late_writes(tmp_path: Path) -> None:
    log = DurableAlarmLog(tmp_path / "a.jsonl", fsync=True)

    async def main() -> int:
        for i in range(50):
            log.write_events([_event(i)], 0.0)
            log.sync_soon()  # at most one fsync in flight; writes during it are marked dirty
        while log._syncing:
            await asyncio.sleep(0.01)
        return int(log._dirty)

    dirty = asyncio.run(main())
    assert dirty == 0  # the last write was covered by an fsync that started after it
    assert log.fsync_s > 0.0 and log.fsync_max_s <= log.fsync_s
    log.close()
    assert len(read_jsonl(tmp_path / "a.jsonl")) == 50


def test_a_failing_fsync_is_swallowed() -> None:
    r, w = os.pipe()  # fsync of a pipe fails (EINVAL), as a failing disk would
    try:
        _fsync_quiet(w)  # must not raise: alarms are still shown and sent
    finally:
        os.close(r)
        os.close(w)
