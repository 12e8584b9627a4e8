"""An onboard log's samples as columns: what ``onboard.prepare`` hands to the aircraft.

Both onboard readers read a log whole, one ``Topic`` (times and one column per signal) per message
or topic. ``build`` merges the thinned topics into log order once, with numpy, and keeps what the
aircraft's per-sample bookkeeping would otherwise work out sample by sample:

- which values are valid: not NaN (the log's "no value", left out) and inside the signal's range
  (``signals.SIGNALS``); a value outside it (or infinite) is a **rejection**, counted where it was
  logged, also in a raw sample the thinning dropped (a single out-of-range spike of a 250 Hz IMU is
  seen whatever the design rate);
- out-of-order samples (a source's time not after its latest: ``in_order``), dropped and counted
  before anything else.

``Columns.samples()`` gives the same data as ``(t, source, updates)`` tuples, one per fed sample
(its rejected values inside), as ``Aircraft.handle_samples`` takes them; ``column_feed`` feeds the
columns themselves.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from ..signals import SIGNALS

Updates = list[tuple[str, float]]
Sample = tuple[float, str, Updates]


@dataclass
class Topic:
    """One message's or topic's samples, read whole: times, SI values, which field fed each signal."""

    t: np.ndarray  # boot time, s
    signals: list[str]
    fields: dict[str, str]  # signal -> "MESSAGE.Field"
    values: np.ndarray  # one column per signal
    order: np.ndarray | None = None  # position in the log (DataFlash: file offset) to merge by, else t

    @property
    def keys(self) -> np.ndarray:
        return self.t if self.order is None else self.order

    def rows(self, keep: np.ndarray) -> Topic:
        return Topic(self.t[keep], self.signals, self.fields, self.values[keep],
                     None if self.order is None else self.order[keep])


def in_order(tp: Topic) -> tuple[Topic, int]:
    """``tp`` without the samples whose time is not after every earlier one of the topic (in log
    order): what the aircraft drops as out of order, and how many."""
    t = tp.t
    if t.size < 2:
        return tp, 0
    prev = np.maximum.accumulate(np.concatenate(([-np.inf], t[:-1])))
    ok = t > prev
    n = int(t.size - np.count_nonzero(ok))
    return (tp, 0) if n == 0 else (tp.rows(ok), n)


def valid_mask(tp: Topic) -> np.ndarray:
    """Per value: inside its signal's range (NaN and infinities are not)."""
    lo = np.array([SIGNALS[s].lo for s in tp.signals])
    hi = np.array([SIGNALS[s].hi for s in tp.signals])
    with np.errstate(invalid="ignore"):
        return (tp.values >= lo) & (tp.values <= hi)


def rejected_mask(tp: Topic) -> np.ndarray:
    """Per value: a value (not NaN) outside its signal's range."""
    return ~valid_mask(tp) & ~np.isnan(tp.values)


@dataclass
class Columns:
    """The fed samples of every source, merged in log order (position ``i`` = the i-th sample fed)."""

    names: list[str]  # source (message / topic) names
    topics: list[Topic]  # per source: its fed rows (all-NaN rows left out)
    valid: list[np.ndarray]  # per source: valid_mask of its rows
    t: np.ndarray  # merged: boot time of each sample
    src: np.ndarray  # merged: source index
    row: np.ndarray  # merged: row in its source
    #: rejections in log order: the merged position they come before (a fed sample's own: its
    #: position) and the signal
    rejected_at: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    rejected_sig: list[str] = field(default_factory=list)
    out_of_order: int = 0

    def __len__(self) -> int:
        return int(self.t.size)

    def positions(self, j: int) -> np.ndarray:
        """Merged positions of source ``j``'s rows, in row order."""
        return np.flatnonzero(self.src == j)

    def updates(self, signals: Iterable[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per signal: the (times, values) the aircraft stores when every sample is fed (the valid
        values of every source, in log order; one of the same time as the one before is no new
        update)."""
        pos = [self.positions(j) for j in range(len(self.names))]
        out = {}
        for s in signals:
            ps, vs = [], []
            for j, tp in enumerate(self.topics):
                if s in tp.signals:
                    c = tp.signals.index(s)
                    ok = self.valid[j][:, c]
                    ps.append(pos[j][ok])
                    vs.append(tp.values[ok, c])
            if not ps:
                continue
            at = np.concatenate(ps)
            o = np.argsort(at, kind="stable")
            t, v = self.t[at[o]], np.concatenate(vs)[o]
            new = np.concatenate(([True], t[1:] != t[:-1]))
            out[s] = (t[new], v[new])
        return out

    def samples(self) -> Iterator[Sample]:
        """Every fed sample as ``(t, source, updates)``; a NaN value is left out, a rejected one kept."""
        rows = []
        for tp in self.topics:
            nan = bool(np.isnan(tp.values).any())
            rows.append([[(s, v) for s, v in zip(tp.signals, r, strict=True) if not nan or v == v]
                         for r in tp.values.tolist()])
        names = self.names
        for tt, si, ri in zip(self.t.tolist(), self.src.tolist(), self.row.tolist(), strict=True):
            yield tt, names[si], rows[si][ri]


def build(topics: dict[str, Topic], dropped: dict[str, Topic] | None = None, out_of_order: int = 0) -> Columns:
    """Merge ``topics`` (each already in order and thinned) in log order (``order``, else time; a stable
    sort: equal keys keep the topics' order); ``dropped`` are the raw rows the thinning left out, whose
    rejections still count (at their place in the log)."""
    names, kept, valid = [], [], []
    for name, tp in topics.items():
        has = ~np.isnan(tp.values).all(axis=1) if tp.values.size else np.zeros(tp.t.size, dtype=bool)
        if not has.all():
            tp = tp.rows(has)
        if tp.t.size:
            names.append(name)
            kept.append(tp)
            valid.append(valid_mask(tp))
    if not kept:
        e = np.zeros(0, dtype=np.int64)
        return Columns([], [], [], np.zeros(0), e, e, out_of_order=out_of_order)
    keys = np.concatenate([tp.keys for tp in kept])
    order = np.argsort(keys, kind="stable")
    t = np.concatenate([tp.t for tp in kept])[order]
    src = np.concatenate([np.full(tp.t.size, j, dtype=np.int64) for j, tp in enumerate(kept)])[order]
    row = np.concatenate([np.arange(tp.t.size, dtype=np.int64) for tp in kept])[order]
    cols = Columns(names, kept, valid, t, src, row, out_of_order=out_of_order)
    merged_keys = keys[order]
    at: list[np.ndarray] = []
    sig: list[str] = []
    for j, tp in enumerate(kept):  # rejections in fed rows: at the row's own position
        bad = ~valid[j] & ~np.isnan(tp.values)
        if bad.any():
            r, c = np.nonzero(bad)
            at.append(cols.positions(j)[r])
            sig += [tp.signals[k] for k in c.tolist()]
    for tp in (dropped or {}).values():  # rejections in dropped rows: before the next fed sample
        bad = rejected_mask(tp)
        if bad.any():
            r, c = np.nonzero(bad)
            at.append(np.searchsorted(merged_keys, tp.keys[r], side="left"))
            sig += [tp.signals[k] for k in c.tolist()]
    if at:
        pos = np.concatenate(at)
        o = np.argsort(pos, kind="stable")
        cols.rejected_at = pos[o]
        cols.rejected_sig = [sig[k] for k in o.tolist()]
    return cols
