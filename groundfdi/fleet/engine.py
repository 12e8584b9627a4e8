"""The Dask side of ``groundfdi fleet``: the client, the map with its faults, the progress bar.

``open_client`` connects to a scheduler (``--scheduler tcp://host:8786``: any Dask deployment,
SSH, Kubernetes, a job queue) or starts a ``LocalCluster`` of process workers (one thread each:
the replay is pure Python and holds the GIL). ``map_logs`` submits one task per job and yields
each job's result once, in completion order: a task whose worker dies is re-run by the scheduler
on another worker (``distributed.scheduler.allowed-failures`` times), and a task that raises, or
that killed every worker it ran on, yields a ``TaskFailed`` with the message instead.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn


@dataclass
class TaskFailed:
    """A task that ended in an exception (or a worker it killed every time): its message."""

    message: str


def open_client(scheduler: str | None = None, workers: int | None = None) -> Any:
    """A ``distributed.Client`` on ``scheduler``, else on a new LocalCluster of ``workers``
    process workers (default: one per core)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as e:
            raise ValueError(f"--scheduler {scheduler}: cannot connect ({e})") from None
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    return Client(cluster)


def close_client(client: Any) -> None:
    cluster = getattr(client, "cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()


def _failure(fut: Any, log: Any) -> TaskFailed:
    """The message of a failed task on ``log``: the exception, or for a task that took down every
    worker it was given to (``KilledWorker``, after ``allowed-failures`` re-runs) how many it killed."""
    from distributed.scheduler import KilledWorker

    try:
        exc = fut.exception()
    except Exception as e:  # the exception itself could not be brought back
        exc = e
    if isinstance(exc, KilledWorker):
        return TaskFailed(f"killed its worker {exc.allowed_failures + 1} times: {log}")
    return TaskFailed(f"{type(exc).__name__}: {exc}")


def map_logs(client: Any, fn: Callable[..., Any], jobs: Sequence[tuple[Any, tuple[Any, ...]]],
             progress: Progress | None = None, label: str = "logs") -> Iterator[tuple[Any, Any]]:
    """Run ``fn(*args)`` for each ``(key, args)`` of ``jobs`` on the cluster; yields ``(key,
    result or TaskFailed)`` once per job as they finish. On an exception out of the loop
    (Ctrl-C) the pending tasks are cancelled."""
    from distributed import as_completed

    if not jobs:
        return
    stamp = f"{time.time_ns():x}"
    futures = {client.submit(fn, *args, key=f"groundfdi-{stamp}-{i}", pure=False): (key, args[0] if args else key)
               for i, (key, args) in enumerate(jobs)}
    task = progress.add_task(label, total=len(jobs), rate="") if progress is not None else None
    t0 = time.perf_counter()
    done = 0
    try:
        for fut in as_completed(futures):
            key, log = futures[fut]
            result = fut.result() if fut.status == "finished" else _failure(fut, log)
            fut.release()
            done += 1
            if progress is not None:
                el = time.perf_counter() - t0
                progress.update(task, completed=done, rate=f"{done / el:.1f} {label}/s" if el > 0 else "")
            yield key, result
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)


def fleet_progress(console: Console) -> Progress:
    """The bar: count, throughput, elapsed and remaining time."""
    return Progress(TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                    console=console, transient=False, disable=not console.is_terminal)


#: logs per task of a summary round (the client holds at most this many summaries per worker at once)
GATHER_CHUNK = 64


def _each_batch(fn: Callable[..., Any], data: list[Any], extra: tuple[Any, ...],
                own: list[tuple[Any, ...]]) -> list[Any]:
    """``fn(d, *extra, *o)`` for the kept data of several logs, in one task."""
    return [fn(d, *extra, *o) for d, o in zip(data, own, strict=True)]


class ClusterCorpus:
    """A ``calibrate.pooled.Corpus`` on the cluster: per-log results kept on the workers as
    futures (a worker lost on the way: the scheduler recomputes its part), small summaries of
    them computed ``GATHER_CHUNK`` logs to a task where the data is and brought back in the logs'
    order, a window of ``GATHER_CHUNK`` logs per worker at a time; a failed task is a
    ValueError naming its log, as the serial calibration would have raised it."""

    def __init__(self, client: Any, progress: Progress | None = None) -> None:
        self.client, self.progress = client, progress

    def __call__(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
        out: list[Any] = [None] * len(args)
        label = getattr(fn, "__name__", "tasks").replace("_", " ")
        for i, result in map_logs(self.client, fn, [(i, a) for i, a in enumerate(args)], self.progress, label):
            if isinstance(result, TaskFailed):
                raise ValueError(f"{args[i][0]}: {result.message}")
            out[i] = result
        return out

    def keep(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
        from distributed import as_completed

        name = getattr(fn, "__name__", "task")
        stamp = f"{time.time_ns():x}"  # a key of its own per keep: a dropped pass's keys are not reused
        futures = [self.client.submit(fn, *a, key=f"groundfdi-{stamp}-{name}-{i}", pure=False)
                   for i, a in enumerate(args)]
        log = {f.key: a[0] if a else i for i, (f, a) in enumerate(zip(futures, args, strict=True))}
        task = self.progress.add_task(name.replace("_", " "), total=len(futures), rate="") if self.progress else None
        t0, done = time.perf_counter(), 0
        try:
            for fut in as_completed(futures):
                if fut.status != "finished":
                    raise ValueError(f"{log[fut.key]}: {_failure(fut, log[fut.key]).message}")
                done += 1
                if self.progress is not None:
                    el = time.perf_counter() - t0
                    self.progress.update(task, completed=done, rate=f"{done / el:.1f} logs/s" if el > 0 else "")
        except BaseException:
            self.drop(futures)
            raise
        return futures

    def each(self, fn: Callable[..., Any], kept: Sequence[Any], *extra: Any,
             per_log: Sequence[tuple[Any, ...]] | None = None) -> Iterator[Any]:
        own = list(per_log) if per_log is not None else [()] * len(kept)
        step = GATHER_CHUNK * max(len(self.client.scheduler_info(n_workers=-1).get("workers", {})), 1)
        for start in range(0, len(kept), step):
            window = range(start, min(start + step, len(kept)))
            where = self.client.who_has([kept[i] for i in window])
            by_worker: dict[str, list[int]] = {}
            for i in window:
                holders = where.get(kept[i].key) or [""]
                by_worker.setdefault(holders[0], []).append(i)
            # one task per worker and chunk, on the data that worker holds: tasks per round ~ logs / GATHER_CHUNK
            batches = [idx[j:j + GATHER_CHUNK] for idx in by_worker.values() for j in range(0, len(idx), GATHER_CHUNK)]
            futures = [self.client.submit(_each_batch, fn, [kept[i] for i in b], extra, [own[i] for i in b],
                                          pure=False) for b in batches]
            try:
                got = self.client.gather(futures)
            except Exception as e:
                raise ValueError(f"{getattr(fn, '__name__', fn)} on a log's statistics: "
                                 f"{type(e).__name__}: {e}") from None
            finally:
                self.client.cancel(futures)
            out: dict[int, Any] = {}
            for b, results in zip(batches, got, strict=True):
                out.update(zip(b, results, strict=True))
            yield from (out[i] for i in window)

    def drop(self, kept: Sequence[Any]) -> None:
        self.client.cancel(list(kept))


def cluster_mapper(client: Any, progress: Progress | None = None) -> ClusterCorpus:
    """The corpus of ``fleet calibrate`` on ``client``'s cluster."""
    return ClusterCorpus(client, progress)
