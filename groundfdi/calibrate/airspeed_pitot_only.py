"""The pitot-only tests' thresholds from fault-free flights: the response test
(``pipelines/airspeed/response.py``) and the fixed-scale triangle (``triangle.py``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..pipelines.airspeed import AirspeedParams
from .pooled import Corpus

#: the triangle's threshold is at least this [m/s]: the scale0 of a pitot calibrated on a few flights
#: is good to ~1 % (0.4 m/s at a light aircraft's cruise)
TRIANGLE_FLOOR = 0.5


def _response_max(f: Any) -> float:
    """The largest response statistic g of one kept flight's armed samples (-inf: none)."""
    r = f[0]
    g = r["response_g"][r["armed"] > 0]
    g = g[np.isfinite(g)]
    return float(g.max()) if g.size else -math.inf


def response_threshold(corpus: Corpus, kept: Sequence[Any], base: AirspeedParams) -> tuple[float, str]:
    """(response_threshold, report line): ``response_margin`` x the largest fault-free g; 0 (the test
    off) when no flight had the IMU."""
    if not base.response_check:
        return base.response_threshold, "response test: off (response_check = false)"
    g = [x for x in corpus.each(_response_max, kept) if math.isfinite(x)]
    if not g:
        return 0.0, "response test: no flight with the IMU's ax and az: off (response_threshold = 0)"
    thr = round(base.response_margin * max(max(g), 1.0), 3)
    return thr, (f"response test ({base.response_window} x {base.response_bin_s:g} s): largest fault-free g "
                 f"{max(g):.2f} (flights {min(g):.2f}..{max(g):.2f}) -> response_threshold {thr} "
                 f"({base.response_margin:g} x)")


def _triangle_max(f: Any) -> float:
    """The largest |b| - k sd of the triangle test over one kept flight's armed samples (-inf: none)."""
    r = f[0]
    lo = r["triangle_lo"][r["armed"] > 0]
    lo = lo[np.isfinite(lo)]
    return float(lo.max()) if lo.size else -math.inf


def triangle_threshold(corpus: Corpus, kept: Sequence[Any], base: AirspeedParams) -> tuple[float, str]:
    """(triangle_threshold, report line): ``triangle_margin`` x the largest fault-free |b| - k sd, at least
    ``TRIANGLE_FLOOR``; 0 (off) when the triangle never became observable."""
    if not base.triangle_check:
        return base.triangle_threshold, "triangle test: off (triangle_check = false)"
    lo = [x for x in corpus.each(_triangle_max, kept) if math.isfinite(x)]
    if not lo:
        return 0.0, "triangle test: the heading never turned enough: off (triangle_threshold = 0)"
    thr = round(max(base.triangle_margin * max(lo), TRIANGLE_FLOOR), 3)
    return thr, (f"triangle test (scale fixed at scale0, {base.triangle_sigmas:g} sd): largest fault-free |b| - k sd "
                 f"{max(lo):.2f} m/s (flights {min(lo):.2f}..{max(lo):.2f}) -> triangle_threshold {thr} m/s "
                 f"({base.triangle_margin:g} x, at least {TRIANGLE_FLOOR:g})")
