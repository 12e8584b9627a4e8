"""``groundfdi demo``: three simulated aircraft streaming MAVLink over loopback UDP
into the live monitor and its dashboard.

- sys1 ``banshee``: the Banshee-style engine airframe; its pitot clogs
  ("frozen": the reading holds) at ``fault_at``;
- sys2 ``citation``: the air-data airframe; airspeed bias +2 m/s at ``fault_at``
  for 30 s, then an AoA drift;
- sys3 ``vireo``: the flying wing; right elevon stuck at -5 deg in the first
  straight-and-level leg after ``fault_at``.

Each flight is simulated into memory first (a ``MavEmitter`` with a list sink:
the same simulators as ``groundfdi simulate``), then streamed paced by its
record times, one datagram per frame, from its own UDP socket, like an
aircraft behind a radio. When a flight ends it starts over, as a vehicle
reboot (the monitor resets that aircraft's pipelines and says so).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..telemetry.encode import MavEmitter

Record = tuple[float, bytes]  # (record time [s, any epoch], frame)
DEMO_DURATION_AFTER_FAULT_S = 180.0


# ---------------------------------------------------------------------- flights
def render(fly: Callable[[MavEmitter], Any], sysid: int, signing_key: bytes | None = None) -> list[Record]:
    """Run a simulator into memory: its frames with their record times."""
    out: list[Record] = []
    em = MavEmitter(lambda t, b: out.append((t, b)), sysid=sysid, compid=1, signing_key=signing_key)
    fly(em)
    return out


def banshee_flight(sysid: int, fault_at: float, seed: int = 1) -> Callable[[MavEmitter], Any]:
    from ..sim import banshee

    p = replace(banshee.scenario_params("banshee_nominal", seed), sysid=sysid,
                duration_s=fault_at + DEMO_DURATION_AFTER_FAULT_S,
                faults=(banshee.Fault("clog", fault_at, 0.0, mode="frozen"),))
    return lambda em: banshee.fly(p, em)


def airdata_flight(sysid: int, fault_at: float, seed: int = 1) -> Callable[[MavEmitter], Any]:
    from ..sim import airdata

    p = airdata.nominal_params(seed, duration_s=fault_at + DEMO_DURATION_AFTER_FAULT_S)
    p = replace(p, sysid=sysid, faults=(
        airdata._fault("airspeed", "bias", fault_at, fault_at + 30.0, 2.0),
        airdata._fault("aoa", "drift", fault_at + 60.0, fault_at + 90.0, 0.01),
    ))
    return lambda em: airdata.fly(p, em)


def vireo_flight(sysid: int, fault_at: float, seed: int = 1) -> Callable[[MavEmitter], Any]:
    from ..sim import vireo

    p = vireo.VireoFlight(duration_s=fault_at + DEMO_DURATION_AFTER_FAULT_S, seed=seed, sysid=sysid,
                          faults=(vireo.StuckElevon("right", -5.0, fault_at, "level"),))
    return lambda em: vireo.fly(p, em)


DEMO_AIRCRAFT: tuple[tuple[int, str, Callable[[int, float], Callable[[MavEmitter], Any]]], ...] = (
    (1, "Banshee-style, pitot clog", banshee_flight),
    (2, "air-data vanes, airspeed bias then AoA drift", airdata_flight),
    (3, "Vireo flying wing, right elevon stuck", vireo_flight),
)


def render_demo_aircraft(sysid: int, fault_at: float) -> list[Record]:
    """One demo aircraft's flight (a top-level function, for a worker process)."""
    for sid, _doc, make in DEMO_AIRCRAFT:
        if sid == sysid:
            return render(make(sysid, fault_at), sysid)
    raise KeyError(sysid)


async def render_all(fault_at: float) -> list[tuple[int, list[Record] | BaseException]]:
    """Simulate the demo flights (a few seconds, in a thread so the dashboard stays live)
    before any of them streams, so no simulator competes with the monitor's event loop
    once the aircraft are flying."""
    out: list[tuple[int, list[Record] | BaseException]] = []
    for sid, _doc, _make in DEMO_AIRCRAFT:
        try:
            out.append((sid, await asyncio.to_thread(render_demo_aircraft, sid, fault_at)))
        except Exception as e:
            out.append((sid, e))
    return out


# ---------------------------------------------------------------------- streaming
class UdpStreamer:
    """Streams records to ``addr`` paced by their record times (``speed`` x real time),
    one datagram per frame, from its own socket. ``loops`` > 1 repeats the flight."""

    def __init__(self, records: Sequence[Record], addr: tuple[str, int], speed: float = 1.0,
                 loops: int = 1) -> None:
        self.records = records
        self.addr = addr
        self.speed = speed
        self.loops = loops
        self.sent = 0
        self.received: list[bytes] = []  # what the monitor sent back (STATUSTEXT, HEARTBEAT)
        self._transport: Any = None
        self.done = asyncio.Event()

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        streamer = self

        class _Proto(asyncio.DatagramProtocol):
            def datagram_received(self, data: bytes, addr: Any) -> None:
                if len(streamer.received) < 10_000:
                    streamer.received.append(data)

        self._transport, _ = await loop.create_datagram_endpoint(
            _Proto, local_addr=("127.0.0.1", 0), remote_addr=self.addr)
        try:
            n = 0
            while self.loops <= 0 or n < self.loops:
                await self._once()
                n += 1
        finally:
            self._transport.close()
            self.done.set()

    async def _once(self) -> None:
        recs = self.records
        if not recs:
            return
        t_first = recs[0][0]
        wall0 = time.monotonic()
        i = 0
        n = len(recs)
        send = self._transport.sendto
        while i < n:
            due = wall0 + (recs[i][0] - t_first) / self.speed
            delay = due - time.monotonic()
            if delay > 0:
                await asyncio.sleep(min(delay, 0.5))
                continue
            now_rec = t_first + (time.monotonic() - wall0) * self.speed
            while i < n and recs[i][0] <= now_rec:
                send(recs[i][1])
                i += 1
                self.sent += 1
            await asyncio.sleep(0)


class SenderThread:
    """The demo aircraft's streamers on their own event loop in a thread: like aircraft behind a
    radio, they keep their pace whatever the monitor's loop is doing (drawing the dashboard, a
    burst of work), so what the pipelines receive does not depend on whether the screen is drawn."""

    def __init__(self) -> None:
        self.streamers: list[UdpStreamer] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._main: asyncio.Future[Any] | None = None

    def start(self, streamers: list[UdpStreamer]) -> None:
        self.streamers = streamers
        ready = threading.Event()

        def run() -> None:
            loop = asyncio.new_event_loop()
            self._loop = loop

            async def main() -> None:
                self._main = asyncio.ensure_future(asyncio.gather(*(s.run() for s in streamers),
                                                                  return_exceptions=True))
                ready.set()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._main

            try:
                loop.run_until_complete(main())
            finally:
                ready.set()
                loop.close()

        self._thread = threading.Thread(target=run, name="demo aircraft", daemon=True)
        self._thread.start()
        ready.wait(5.0)

    def stop(self) -> None:
        """Stop streaming (from any thread) and wait for the thread."""
        if self._thread is None:
            return
        loop, main = self._loop, self._main
        if loop is not None and main is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
                loop.call_soon_threadsafe(main.cancel)
        self._thread.join(5.0)


def merge(*streams: Iterable[Record]) -> list[Record]:
    """Several aircraft on one link: records merged by time (stable)."""
    out = [r for s in streams for r in s]
    out.sort(key=lambda r: r[0])
    return out


# ---------------------------------------------------------------------- the demo
def demo_alarm_log() -> Path:
    """The demo's alarm log: in the user's state directory ($XDG_STATE_HOME/groundfdi, else
    ~/.local/state/groundfdi), not the working directory."""
    base = Path(os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state") / "groundfdi"
    base.mkdir(parents=True, exist_ok=True)
    return base / "demo-alarms.jsonl"


async def run_demo(port: int = 0, fault_at: float = 60.0, speed: float = 1.0, dashboard: bool = True,
                   alarm_log: str | None = None,
                   statustext_out: list[str] | None = None, duration: float | None = None,
                   config: Any = None, on_monitor: Callable[[Any], None] | None = None,
                   record: str | None = None, console: Any = None) -> int:
    """Run the demo until Ctrl-C / ``q`` / ``duration``; ``on_monitor`` gets the monitor
    (tests look at it afterwards); ``console``: where the dashboard or the events go."""
    from rich.console import Console

    from ..sinks import ConsoleSink
    from .daemon import Monitor
    from .terminal import load_config, run_monitor

    cfg = config if config is not None else load_config(None)
    cfg = replace(cfg, require_signing=False, signing_key_file="")
    if alarm_log is None:
        alarm_log = str(demo_alarm_log())
    if console is None:
        console = Console() if not dashboard else Console(stderr=True)
    sinks = [ConsoleSink(console)] if not dashboard else []
    mon = Monitor(cfg, [f"udpin:127.0.0.1:{port}"], statustext_out or [], alarm_log, sinks=sinks, record=record)
    if on_monitor is not None:
        on_monitor(mon)
    sender = SenderThread()

    async def feed() -> None:
        while mon.links[0].local_address is None:  # open once run_monitor has started the monitor
            await asyncio.sleep(0.05)
        addr = ("127.0.0.1", mon.links[0].local_address[1])
        flights = await render_all(fault_at)
        streamers = []
        for sysid, recs in flights:
            if isinstance(recs, BaseException):  # a simulator being finished must not stop the demo
                mon.warnings.append(f"sys{sysid}: simulator failed: {type(recs).__name__}: {recs}")
                continue
            streamers.append(UdpStreamer(recs, addr, speed=speed, loops=0))
        sender.start(streamers)

    feeder = asyncio.create_task(feed())

    async def stop_streams() -> None:
        feeder.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await feeder
        await asyncio.to_thread(sender.stop)

    if not dashboard:
        console.print(f"groundfdi demo: 3 simulated aircraft, faults from t = {fault_at:.0f} s "
                      f"({speed:g}x real time); Ctrl-C to stop", highlight=False)
    return await run_monitor(mon, dashboard=dashboard, duration=duration, console=console,
                             extra=stop_streams)

