"""The dashboard's frame budget (monitor/render_budget.py) on a fake clock: drawing never takes
more than its share of the loop, a frame waits while packets wait (up to a bound), and the
screen is drawn again as soon as ingestion has caught up."""

from __future__ import annotations

from groundfdi.monitor.render_budget import DEFER_POLL_S, MAX_DEFER_S, REFRESH_S, RENDER_SHARE, RenderBudget


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class SlowLive:
    """A screen that takes ``cost`` seconds to draw (advancing the fake clock)."""

    def __init__(self, clock: Clock, cost: float) -> None:
        self.clock, self.cost, self.drawn = clock, cost, 0

    def update(self, _r: object, refresh: bool = False) -> None:
        self.clock.t += self.cost
        self.drawn += 1


def run(budget: RenderBudget, live: SlowLive, clock: Clock, seconds: float, behind=lambda t: False) -> None:
    while clock.t < seconds:
        wait = budget.frame(live, None, behind(clock.t))
        clock.t += wait


def test_a_fast_screen_is_drawn_at_the_refresh_rate() -> None:
    clock = Clock()
    b, live = RenderBudget(clock), SlowLive(clock, 0.005)
    run(b, live, clock, 10.0)
    assert abs(live.drawn - 10.0 / (REFRESH_S + 0.005)) <= 2


def test_a_slow_screen_gets_fewer_frames_never_more_than_its_share() -> None:
    clock = Clock()
    b, live = RenderBudget(clock), SlowLive(clock, 0.2)  # a loaded machine: 200 ms a frame
    run(b, live, clock, 60.0)
    share = b.stats.render_s / clock.t
    assert share <= RENDER_SHARE / (1 + RENDER_SHARE) + 1e-9  # draw / (draw + wait) with wait = draw / share
    assert share > 0.5 * RENDER_SHARE  # and it does draw
    assert b.stats.frames == live.drawn and abs(b.stats.render_ms - 200.0) < 1e-6


def test_frames_wait_while_packets_wait_but_not_forever() -> None:
    clock = Clock()
    b, live = RenderBudget(clock), SlowLive(clock, 0.01)
    b.frame(live, None, behind=False)  # one frame at t = 0
    run(b, live, clock, 1.0, behind=lambda t: True)  # packets waiting for a second: deferred
    assert live.drawn == 1 and b.stats.deferred >= int(0.9 / DEFER_POLL_S)
    run(b, live, clock, 10.0, behind=lambda t: True)  # never caught up: drawn every MAX_DEFER_S
    assert 1 + int(9.0 / MAX_DEFER_S) - 1 <= live.drawn <= 1 + int(10.0 / MAX_DEFER_S) + 1
    drawn = live.drawn
    b.frame(live, None, behind=False)  # caught up: drawn at once
    assert live.drawn == drawn + 1
