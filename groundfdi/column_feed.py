"""Feeding an onboard log's columns to its aircraft: only the samples a pipeline consumes.

``Aircraft.handle_samples`` takes one sample at a time: count it, rate it, range-check and store
each value, step the pipelines it triggers. For a log read whole (``telemetry.columns.Columns``)
most of that is known in advance, per column, with numpy; ``plan`` works out, for one aircraft:

- where each pipeline steps: a sample carrying one of its trigger signals (a valid value), and for
  the periodic ones (``tick_s``) the samples at which the aircraft's one-second tick falls due, in
  the order ``Aircraft._apply`` steps them; less, for a pipeline that can say which of those steps
  change no alarm state (``Pipeline.quiet_steps``: health), from a fresh start, recording no series,
  with no rate gate: the state the skipped steps would leave is ``resume``d before the next step;
- which samples must reach the aircraft for every step to see the ``SignalState`` the
  sample-by-sample path would give it: for each signal a pipeline ``reads`` (``Pipeline.reads``,
  None: all), the last sample of that signal at or before each of its steps; for each signal a
  rate gate measures (``RateGate.needs``), every sample, stored with ``SignalState.store`` so its
  rate statistics are the same. The others carry values no step reads before they are replaced,
  and are left out;
- the rejections (a value outside its range, counted where it was logged) are counted before the
  first sample fed after them, whatever the thinning; the link counters (samples, per-source
  counts and rates) come from the whole columns.

``Aircraft.handle_columns`` runs the plan; ``tests/test_column_feed.py`` checks it against
``handle_samples`` on the same logs, ``tests/test_quiet_steps.py`` the skipped steps against every
step taken.
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .alarms import PipelineAlarms
from .events import Event
from .pipeline import Pipeline, due_positions
from .telemetry.columns import Columns

if TYPE_CHECKING:
    from .aircraft import Aircraft

#: the aircraft's tick: a tick falls due this long after the last; one this far behind it restarts
TICK_S = 1.0
TICK_BACK_S = 2.0
#: samples between two progress reports
PROGRESS_EVERY = 0x4000


@dataclass
class Plan:
    kept: list[int]  # merged positions fed to the aircraft, in log order
    fires: list[tuple[Pipeline, ...]]  # per kept position: the pipelines stepped there, in order
    exact: set[str]  # signals stored with SignalState.store (a rate gate measures them)
    next_tick: float  # the aircraft's next tick after the last sample
    #: merged position -> (pipeline, state) to resume before stepping there (``Pipeline.quiet_steps``);
    #: position ``len(cols)``: after the last sample
    resume: dict[int, list[tuple[Pipeline, Any]]] = field(default_factory=dict)


def tick_positions(t: np.ndarray, next_tick: float) -> tuple[list[int], float]:
    """Merged positions at which the aircraft's tick falls due (``Aircraft._apply``: at a sample at or
    after the due time, or far before it: a clock step), and the due time after the last."""
    return due_positions(t, next_tick, TICK_S, TICK_BACK_S)


def _split(cols: Columns) -> list[np.ndarray]:
    """Merged positions of each source's rows, in row order."""
    return [cols.positions(j) for j in range(len(cols.names))]


def plan(cols: Columns, pipelines: list[Pipeline], ticked: list[Pipeline],
         by_trigger: dict[str, list[Pipeline]], needs: Iterable[str], next_tick: float,
         quiet: dict[Pipeline, PipelineAlarms] | None = None) -> Plan:
    """What of ``cols`` to feed, and where each pipeline steps (see the module docstring); the
    pipelines of ``quiet`` (with their alarm states) are asked which of their steps are needed
    (``Pipeline.quiet_steps``), the others step at every sample that triggers them."""
    n = len(cols)
    pos = _split(cols)
    where: dict[str, list[tuple[int, int, np.ndarray]]] = {}  # signal -> (source, column, valid rows' positions)
    for j, tp in enumerate(cols.topics):
        for c, s in enumerate(tp.signals):
            where.setdefault(s, []).append((j, c, pos[j][cols.valid[j][:, c]]))
    at, by_pos = {}, {}
    for s, v in where.items():
        cat = np.concatenate([x[2] for x in v]) if len(v) > 1 else v[0][2]
        by_pos[s] = np.argsort(cat, kind="stable") if len(v) > 1 else None
        at[s] = cat if by_pos[s] is None else cat[by_pos[s]]

    def values(s: str) -> np.ndarray:
        """The valid values of ``s`` in the order of ``at[s]``."""
        v = np.concatenate([cols.topics[j].values[cols.valid[j][:, c], c] for j, c, _ in where[s]])
        o = by_pos[s]
        return v if o is None else v[o]
    ticks, nt = tick_positions(cols.t, next_tick) if ticked else ([], next_tick)
    tick = np.zeros(n, dtype=bool)
    tick[ticks] = True
    # the pipelines each sample steps: by which of its trigger columns are valid (and the tick)
    step = tick.copy()
    code = np.zeros(n, dtype=np.int64)
    trig_cols: list[list[int]] = []
    for j, tp in enumerate(cols.topics):
        tc = [c for c, s in enumerate(tp.signals) if by_trigger.get(s)]
        trig_cols.append(tc)
        if tc:
            bits = (cols.valid[j][:, tc] * (1 << np.arange(len(tc)))).sum(axis=1)
            code[pos[j]] = bits
            step[pos[j][bits > 0]] = True
    steps = np.flatnonzero(step)
    # one pipeline tuple per kind of step (source, valid trigger columns, tick): few kinds, many steps
    kinds, kind_of = np.unique((code[steps] * 2 + tick[steps]) * len(cols.names) + cols.src[steps],
                               return_inverse=True)
    fires: list[tuple[Pipeline, ...]] = []
    for key in kinds.tolist():
        j, rest = key % len(cols.names), key // len(cols.names)
        k, tk = rest >> 1, rest & 1
        fired: list[Pipeline] = []
        sigs = cols.topics[j].signals
        for b, c in enumerate(trig_cols[j]):
            if k >> b & 1:
                for p in by_trigger[sigs[c]]:
                    if p not in fired:
                        fired.append(p)
        if tk:
            fired += [p for p in ticked if p not in fired]
        fires.append(tuple(fired))
    resume: dict[int, list[tuple[Pipeline, Any]]] = {}
    if quiet:
        steps, kind_of, fires = _quiet(cols, steps, kind_of, fires, quiet, at, values, resume)
    # what must be fed: the steps, the last value of each read signal before each step, every
    # value of a signal a rate gate measures
    keep = np.zeros(n, dtype=bool)
    keep[steps] = True
    exact = {s for s in needs if s in at}
    for s in exact:
        keep[at[s]] = True
    for p in pipelines:
        sp = steps[np.array([p in f for f in fires], dtype=bool)[kind_of]]
        if not sp.size:
            continue
        reads = p.reads
        for s in (at if reads is None else reads):
            ps = at.get(s)
            if ps is None or s in exact:
                continue
            k = np.searchsorted(ps, sp, side="right") - 1
            keep[ps[k[k >= 0]]] = True
    kept = np.flatnonzero(keep)
    kind = np.full(n, len(fires), dtype=np.int64)  # (the last: no step)
    kind[steps] = kind_of
    table = [*fires, ()]
    return Plan(kept.tolist(), [table[k] for k in kind[kept].tolist()], exact, nt, resume)


def _quiet(cols: Columns, steps: np.ndarray, kind_of: np.ndarray, fires: list[tuple[Pipeline, ...]],
           quiet: dict[Pipeline, PipelineAlarms], at: dict[str, np.ndarray], values: Callable[[str], np.ndarray],
           resume: dict[int, list[tuple[Pipeline, Any]]]) -> tuple[np.ndarray, np.ndarray, list[tuple[Pipeline, ...]]]:
    """``steps`` (merged positions), their kinds and the kinds' pipelines without the steps the
    ``quiet`` pipelines do not need; fills ``resume``."""
    skip = np.zeros(steps.size, dtype=np.int64)  # per step: bit b set = quiet pipeline b not stepped
    bit: dict[Pipeline, int] = {}
    for p, alarms in quiet.items():
        mine = np.flatnonzero(np.array([p in f for f in fires], dtype=bool)[kind_of])
        sp = steps[mine]

        def latest(s: str, sp: np.ndarray = sp) -> tuple[np.ndarray, np.ndarray]:
            ps = at.get(s)
            if ps is None or not ps.size:
                return np.full(sp.size, np.nan), np.full(sp.size, -np.inf)
            k = np.searchsorted(ps, sp, side="right") - 1
            has = k >= 0
            k = np.clip(k, 0, None)
            return np.where(has, values(s)[k], np.nan), np.where(has, cols.t[ps[k]], -np.inf)

        q = p.quiet_steps(cols.t[sp], latest, alarms) if sp.size else None
        if q is None:
            continue
        bit[p] = b = len(bit)
        skip[mine[~q.needed]] |= 1 << b
        for k, state in q.resume.items():
            resume.setdefault(int(sp[k]) if k < sp.size else len(cols), []).append((p, state))
    if not bit:
        return steps, kind_of, fires
    kinds, kind_of = np.unique(kind_of * (1 << len(bit)) + skip, return_inverse=True)
    fires = [tuple(p for p in fires[key >> len(bit)] if not (p in bit and key >> bit[p] & 1))
             for key in kinds.tolist()]
    stepped = np.array([bool(f) for f in fires], dtype=bool)[kind_of]
    kinds_left, kind_of = np.unique(kind_of[stepped], return_inverse=True)
    return steps[stepped], kind_of, [fires[k] for k in kinds_left.tolist()]


def link_counts(cols: Columns) -> tuple[dict[str, int], dict[str, float], dict[str, float]]:
    """Per source: samples fed, last time, and the receive-interval average ``LinkStats`` keeps
    (``interval += RATE_GAIN * (dt - interval)``, from the first interval), from the whole columns."""
    from scipy.signal import lfilter

    from .aircraft import RATE_GAIN

    counts, last, interval = {}, {}, {}
    for j, name in enumerate(cols.names):
        t = cols.topics[j].t
        counts[name] = int(t.size)
        last[name] = float(t[-1])
        dt = np.diff(t)
        if dt.size:
            y, _ = lfilter([RATE_GAIN], [1.0, RATE_GAIN - 1.0], dt[1:], zi=[(1.0 - RATE_GAIN) * dt[0]])
            interval[name] = float(y[-1]) if y.size else float(dt[0])
    return counts, last, interval


def feed(ac: Aircraft, cols: Columns, t0: float, sink: Callable[[list[Event]], None] | None = None,
         progress: Callable[[int], None] | None = None) -> int:
    """Run ``plan`` on aircraft ``ac`` (its own state: this is ``Aircraft.handle_columns``); returns
    how many samples it fed. ``progress(i)`` hears, now and then, how far in the log it is."""
    n = len(cols)
    if not n:
        return 0
    collecting = gc.isenabled()
    gc.disable()  # (the loop makes many small objects and no cycle: the collector would only re-scan the heap)
    try:
        return _feed(ac, cols, t0, sink, progress)
    finally:
        if collecting:
            gc.enable()


def _feed(ac: Aircraft, cols: Columns, t0: float, sink: Callable[[list[Event]], None] | None,
          progress: Callable[[int], None] | None) -> int:
    n = len(cols)
    needs = {s for g in ac.gates.values() for s in g.needs}
    # (a pipeline may skip steps only from a fresh start, with no rate gate to feed and no series to record)
    quiet = None if ac.record_series or ac.sig.value else \
        {p: ac.alarms[p.name] for p in ac.pipelines if not ac.gates[p.name].needs}
    pl = plan(cols, ac.pipelines, ac._ticked, ac._by_trigger, needs, ac._next_tick, quiet)
    resume = pl.resume
    sig = ac.sig
    value, time, source, store, rejected = sig.value, sig.time, sig.source, sig.store, sig.rejected
    step = ac._step
    spec = [[(c, s, s in pl.exact) for c, s in enumerate(tp.signals)] for tp in cols.topics]
    kept = np.asarray(pl.kept, dtype=np.int64)
    ksrc, krow = cols.src[kept], cols.row[kept]
    data: list[Any] = [None] * kept.size
    for j, tp in enumerate(cols.topics):  # the kept rows' values and valid flags, as lists
        sel = np.flatnonzero(ksrc == j)
        rows = krow[sel]
        ok = cols.valid[j][rows]
        oks = [None] * rows.size if ok.all() else ok.tolist()  # None: every value of the row valid
        for q, v, o in zip(sel.tolist(), tp.values[rows].tolist(), oks, strict=True):
            data[q] = (j, v, o)
    names = cols.names
    rej_at, rej_sig = cols.rejected_at.tolist(), cols.rejected_sig
    r, nr = 0, len(rej_at)
    tell = PROGRESS_EVERY if progress is not None else n
    for i, t, (j, vals, ok), fired in zip(pl.kept, cols.t[kept].tolist(), data, pl.fires, strict=True):
        if i >= tell and progress is not None:
            progress(i)
            tell = i + PROGRESS_EVERY
        while r < nr and rej_at[r] <= i:
            s = rej_sig[r]
            rejected[s] = rejected.get(s, 0) + 1
            r += 1
        name = names[j]
        for c, s, exact in spec[j]:
            if ok is None or ok[c]:
                if exact:
                    store(s, vals[c], t, name)
                else:
                    value[s] = vals[c]
                    time[s] = t
                    source[s] = name
        if resume and i in resume:
            for p, state in resume[i]:
                p.resume(state)
        for p in fired:
            evs = step(p, t, t - t0)
            if evs and sink is not None:
                sink(evs)
    for s in rej_sig[r:]:
        rejected[s] = rejected.get(s, 0) + 1
    for p, state in resume.get(n, ()):
        p.resume(state)
    link = ac.link
    counts, last, interval = link_counts(cols)
    link.messages += n
    for name, k in counts.items():
        link.count[name] += k
        ac._last_t[name] = last[name]
    link.interval.update(interval)
    link.out_of_order += cols.out_of_order
    if link.first_heard != link.first_heard:
        link.first_heard = float(cols.t[0])
    link.last_heard = ac.t = float(cols.t[-1])
    ac.t_rel = ac.t - t0
    ac._next_tick = pl.next_tick
    return len(pl.kept)
