"""When the dashboard draws: a fixed fastest refresh, a share of the loop's time, never ahead of
ingestion. Drawing runs on the monitor's own event loop (no second thread reads the state the
loop changes), so a frame is time the packets wait; the budget keeps that time small and puts it
where no packet is waiting."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

REFRESH_S = 0.25  # fastest refresh
RENDER_SHARE = 0.1  # drawing takes at most this share of the loop's time
MAX_DEFER_S = 2.0  # a frame waits for ingestion at most this long
DEFER_POLL_S = 0.05


@dataclass
class FrameStats:
    frames: int = 0
    deferred: int = 0  # frames put off because packets were waiting
    render_s: float = 0.0  # total and worst time spent drawing
    render_max_s: float = 0.0

    @property
    def render_ms(self) -> float:
        return 1e3 * self.render_s / self.frames if self.frames else math.nan


class RenderBudget:
    """When to draw: every ``REFRESH_S`` at most, never more than ``RENDER_SHARE`` of the loop's
    time (a slow terminal or a busy machine gets fewer frames, not later packets), and never
    ahead of ingestion: while packets wait (the aircraft queues, a socket drained in a burst)
    the frame is deferred, up to ``MAX_DEFER_S``, so the screen is at worst that stale."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.clock = clock
        self.stats = FrameStats()
        self._cost = 0.0  # EWMA of the render time
        self._last = -math.inf

    def frame(self, live: Any, dash: Any, behind: bool) -> float:
        """Draw now unless ingestion is behind; returns how long to wait for the next frame."""
        now = self.clock()
        if behind and now - self._last < MAX_DEFER_S:
            self.stats.deferred += 1
            return DEFER_POLL_S
        self.draw(live, dash)
        return max(REFRESH_S, self._cost / RENDER_SHARE)

    def draw(self, live: Any, dash: Any) -> None:
        t0 = self.clock()
        live.update(dash, refresh=True)
        dt = self.clock() - t0
        self._last = t0 + dt
        self._cost = dt if not self.stats.frames else self._cost + 0.2 * (dt - self._cost)
        self.stats.frames += 1
        self.stats.render_s += dt
        self.stats.render_max_s = max(self.stats.render_max_s, dt)
