"""The pitot-only tests' thresholds from fault-free flights: the response test
(``pipelines/airspeed/response.py``) and the fixed-scale triangle (``triangle.py``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import partial
from typing import Any

import numpy as np

from ..pipelines.airspeed import AirspeedParams
from .pooled import Corpus

#: the triangle's threshold is at least this [m/s]: the scale0 of a pitot calibrated on a few flights
#: is good to ~1 % (0.4 m/s at a light aircraft's cruise)
TRIANGLE_FLOOR = 0.5


def _armed_max(f: Any, series: str) -> float:
    """The largest value of ``series`` over one kept flight's armed samples (-inf: none): the
    response statistic g, or the triangle's |b| - k sd."""
    r = f[0]
    x = r[series][r["armed"] > 0]
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else -math.inf


def response_threshold(corpus: Corpus, kept: Sequence[Any], base: AirspeedParams) -> tuple[float, str]:
    """(response_threshold, report line): ``response_margin`` x the largest fault-free g; 0 (the test
    off) when no flight had the IMU."""
    if not base.response_check:
        return base.response_threshold, "response test: off (response_check = false)"
    g = [x for x in corpus.each(partial(_armed_max, series="response_g"), kept) if math.isfinite(x)]
    if not g:
        return 0.0, "response test: no flight with the IMU's ax and az: off (response_threshold = 0)"
    thr = round(base.response_margin * max(max(g), 1.0), 3)
    return thr, (f"response test ({base.response_window} x {base.response_bin_s:g} s): largest fault-free g "
                 f"{max(g):.2f} (flights {min(g):.2f}..{max(g):.2f}) -> response_threshold {thr} "
                 f"({base.response_margin:g} x)")


def triangle_threshold(corpus: Corpus, kept: Sequence[Any], base: AirspeedParams) -> tuple[float, str]:
    """(triangle_threshold, report line): ``triangle_margin`` x the largest fault-free |b| - k sd, at least
    ``TRIANGLE_FLOOR``; 0 (off) when the triangle never became observable."""
    if not base.triangle_check:
        return base.triangle_threshold, "triangle test: off (triangle_check = false)"
    lo = [x for x in corpus.each(partial(_armed_max, series="triangle_lo"), kept) if math.isfinite(x)]
    if not lo:
        return 0.0, "triangle test: the heading never turned enough: off (triangle_threshold = 0)"
    thr = round(max(base.triangle_margin * max(lo), TRIANGLE_FLOOR), 3)
    return thr, (f"triangle test (scale fixed at scale0, {base.triangle_sigmas:g} sd): largest fault-free |b| - k sd "
                 f"{max(lo):.2f} m/s (flights {min(lo):.2f}..{max(lo):.2f}) -> triangle_threshold {thr} m/s "
                 f"({base.triangle_margin:g} x, at least {TRIANGLE_FLOOR:g})")
