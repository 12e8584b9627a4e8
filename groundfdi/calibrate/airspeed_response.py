"""The response test's threshold (``pipelines/airspeed/response.py``) from fault-free flights."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..pipelines.airspeed import AirspeedParams
from .pooled import Corpus


def _response_max(f: Any) -> float:
    """The largest response statistic g of one kept flight's armed samples (-inf: none)."""
    r = f[0]
    g = r["response_g"][r["armed"] > 0]
    g = g[np.isfinite(g)]
    return float(g.max()) if g.size else -math.inf


def response_threshold(corpus: Corpus, kept: Sequence[Any], base: AirspeedParams) -> tuple[float, str]:
    """(response_threshold, report line): ``response_margin`` x the largest fault-free g; inf (the test
    off) when no flight had the IMU."""
    if not base.response_check:
        return base.response_threshold, "response test: off (response_check = false)"
    g = [x for x in corpus.each(_response_max, kept) if math.isfinite(x)]
    if not g:
        return math.inf, "response test: no flight with the IMU's ax and az: off (response_threshold = inf)"
    thr = round(base.response_margin * max(max(g), 1.0), 3)
    return thr, (f"response test ({base.response_window} x {base.response_bin_s:g} s): largest fault-free g "
                 f"{max(g):.2f} (flights {min(g):.2f}..{max(g):.2f}) -> response_threshold {thr} "
                 f"({base.response_margin:g} x)")
