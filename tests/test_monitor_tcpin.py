"""A TCP listener link (``tcpin:``): two clients at once, each stream parsed on its own."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from flightgen import Flight, write_flight
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from test_monitor import health_only_config, records, with_monitor

from groundfdi.monitor.udp import parse_url


def test_tcpin_url_and_loopback_rule() -> None:
    assert parse_url("tcpin:127.0.0.1:5760") == ("tcpin", "127.0.0.1", 5760, 0)
    from groundfdi.monitor.daemon import Monitor
    from groundfdi.profile import MonitorConfig

    with pytest.raises(ValueError, match="allow-remote"):
        Monitor(MonitorConfig(), ["tcpin:0.0.0.0:0"], [], "")


def test_two_tcp_clients_interleaved_are_both_decoded(tmp_path: Path) -> None:
    from groundfdi.monitor.daemon import Monitor

    frozen = write_flight(tmp_path / "f.tlog", Flight(duration=14.0, freeze_airspeed_at=4.0, gcs_statustext=False))
    frames = [b for _t, b in records(frozen)][:300]
    blob = b"".join(frames)
    replies: list[bytes] = []

    async def client(port: int, delay: float) -> None:
        await asyncio.sleep(delay)
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        for i in range(0, len(blob), 97):  # chunks cutting frames, interleaved with the other client's
            writer.write(blob[i:i + 97])
            await writer.drain()
            await asyncio.sleep(0.001)
        try:
            replies.append(await asyncio.wait_for(reader.read(4096), 3.0))
        except TimeoutError:
            pass
        writer.close()

    async def body(mon: Monitor) -> None:
        port = mon.links[0].local_address[1]
        sender = asyncio.gather(client(port, 0.0), client(port, 0.0005))
        for _ in range(300):
            if mon.links[0].counters.messages >= 2 * len(frames):
                break
            await asyncio.sleep(0.02)
        mon.send_heartbeat()
        await sender

    async def main() -> Monitor:
        mon = Monitor(health_only_config(tmp_path), ["tcpin:127.0.0.1:0"], [], tmp_path / "a.jsonl")
        await with_monitor(mon, lambda: body(mon))
        return mon

    mon = asyncio.run(main())
    link = mon.links[0]
    assert link.counters.messages == 2 * len(frames)
    assert link.counters.junk == 0
    assert sorted(mon.router.aircraft) == [1]
    # our HEARTBEAT reached both clients
    assert len(replies) == 2
    for data in replies:
        mav = mavlink2.MAVLink(None)
        assert any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 254 for m in mav.parse_buffer(data) or [])


def test_a_tcp_link_whose_server_closes_reconnects_and_says_so(tmp_path: Path,
                                                               caplog: pytest.LogCaptureFixture) -> None:
    """`--connect tcp:` to a server that hangs up after its first frames: the link says it is
    reconnecting, connects again, the second connection's frames are decoded, and the heartbeats
    sent meanwhile raise no asyncio 'socket.send() raised exception.' noise."""
    from groundfdi.monitor.daemon import Monitor

    log = write_flight(tmp_path / "f.tlog", Flight(duration=8.0, gcs_statustext=False))
    frames = [b for _t, b in records(log)]
    half = len(frames) // 2
    seen: dict[str, object] = {}
    states: set[str] = set()
    conns: list[int] = []

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        conns.append(1)
        part = frames[:half] if len(conns) == 1 else frames[half:]
        writer.write(b"".join(part))
        await writer.drain()
        if len(conns) == 1:
            await asyncio.sleep(0.3)
            writer.close()  # the second connection stays open until the monitor stops

    async def main() -> None:
        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        mon = Monitor(health_only_config(tmp_path), [f"tcp:127.0.0.1:{port}"], [], "", fsync=False)

        async def body() -> None:
            for _ in range(60):  # heartbeats go to the closed connection meanwhile
                mon.send_heartbeat()
                states.add(mon.links[0].state)
                await asyncio.sleep(0.1)
                if mon.links[0].reconnects and mon.links[0].counters.messages >= len(frames) - 5:
                    break

        await with_monitor(mon, body)
        server.close()
        seen["mon"] = mon

    with caplog.at_level("WARNING", logger="asyncio"):
        asyncio.run(main())
    mon = seen["mon"]
    assert "closed by the peer, reconnecting" in states
    assert mon.links[0].reconnects == 1 and len(conns) == 2 and mon.links[0].state == ""
    assert mon.links[0].counters.messages >= len(frames) - 5  # both halves decoded
    assert not [r for r in caplog.records if "socket.send() raised exception" in r.getMessage()]
