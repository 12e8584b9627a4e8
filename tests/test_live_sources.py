"""Real pymavlink connections on loopback as replay sources (UDP and TCP, both directions).

A sender thread plays a short flight's frames through
``mavutil.mavlink_connection(...)``; ``replay`` reads the other end through
its pymavlink connection string and must see the messages and the aircraft.
Free ports, bounded timeouts: the read ends after a short silence.
"""

from __future__ import annotations

import functools
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from flightgen import Flight, write_flight
from pymavlink import mavutil

from groundfdi.events import FAULTS
from groundfdi.profile import load_profile
from groundfdi.replay import replay
from groundfdi.telemetry import tlog
from groundfdi.telemetry.tlog import ReadStats, is_tlog_path, read_connection

SILENCE_S = 1.0  # the live read ends after this much silence (the default 5 s is for people)

HEALTH_ONLY = """
[airframe]
name = "livewing"
stall_speed = 25.0

[pipelines]
run = ["health"]
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("live")
    (d / "livewing.toml").write_text(HEALTH_ONLY)
    # import every pipeline now: a first-aircraft profile load of seconds while the socket
    # is bound but unread would overrun the UDP receive buffer
    load_profile(d / "livewing.toml")
    data = write_flight(d / "f.tlog", Flight(duration=4.0, seed=6)).read_bytes()
    frames = []
    i = 0
    while i < len(data):
        flen = 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        frames.append(data[i + 8 : i + 8 + flen])
        i += 8 + flen
    return {"profile": str(d / "livewing.toml"), "frames": frames}


@pytest.fixture
def short_silence(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tlog, "read_connection", functools.partial(read_connection, timeout_s=SILENCE_S))


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bound(port: int, proto: str) -> bool:
    """Whether a local socket is bound (UDP) / listening (TCP) on ``port`` (Linux /proc)."""
    try:
        lines = Path(f"/proc/net/{proto}").read_text().splitlines()[1:]
    except OSError:
        return True  # no /proc: the caller's grace sleep has to do
    for ln in lines:
        f = ln.split()
        if int(f[1].rsplit(":", 1)[1], 16) == port and (proto == "udp" or f[3] == "0A"):
            return True
    return False


def wait_bound(port: int, proto: str, timeout: float = 5.0) -> None:
    end = time.monotonic() + timeout
    while not bound(port, proto):
        if time.monotonic() > end:
            raise TimeoutError(f"nothing bound on {proto} port {port}")
        time.sleep(0.01)
    time.sleep(0.05)


def send_frames(conn: Any, frames: list[bytes]) -> None:
    for k, fr in enumerate(frames):
        conn.write(fr)
        if k % 10 == 9:
            time.sleep(0.002)  # a link, not a firehose: no receive buffer overrun


class Sender(threading.Thread):
    def __init__(self, fn: Callable[[], None]) -> None:
        super().__init__(daemon=True)
        self.fn = fn
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            self.fn()
        except BaseException as e:  # reported by the test
            self.error = e


def check_replay(res: Any, frames: list[bytes], exact: bool) -> None:
    rep = res.report
    sent_ac = sum(1 for fr in frames if fr[5] == 1)
    assert [a["sysid"] for a in rep["aircraft"]] == [1]
    ac = rep["aircraft"][0]
    assert ac["airframe"] == "livewing"
    if exact:
        assert rep["messages"] == len(frames)
    else:
        assert rep["messages"] >= 0.9 * len(frames)
    assert rep["read_stats"]["records"] == rep["messages"]
    assert ac["link"]["messages"] >= 0.9 * sent_ac - 1
    assert ac["link"]["rates_hz"]["ATTITUDE"] > 0
    assert rep["ignored"].get("gcs", 0) >= 1  # the GCS on sysid 255 was heard, not an aircraft
    assert not [e for e in res.events if e["fault"] in FAULTS and e["severity"] != "info"]


def test_connection_strings_are_not_tlog_paths() -> None:
    for url in ("udpin:127.0.0.1:14550", "tcp:127.0.0.1:5760", "tcpin:0.0.0.0:5760"):
        assert not is_tlog_path(url)
    assert is_tlog_path("flight.tlog")


def test_replay_from_udpin(setup: dict[str, Any], short_silence: None) -> None:
    frames = setup["frames"]
    port = free_port(socket.SOCK_DGRAM)

    def send() -> None:
        wait_bound(port, "udp")
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}")
        try:
            send_frames(conn, frames)
        finally:
            conn.close()

    sender = Sender(send)
    sender.start()
    t0 = time.monotonic()
    res = replay(f"udpin:127.0.0.1:{port}", airframe=setup["profile"])
    sender.join(5.0)
    assert sender.error is None
    assert time.monotonic() - t0 < 10.0
    check_replay(res, frames, exact=False)


def test_replay_from_tcpin(setup: dict[str, Any], short_silence: None) -> None:
    """The monitor listens (tcpin:), the vehicle side connects (tcp:)."""
    frames = setup["frames"]
    port = free_port(socket.SOCK_STREAM)

    def send() -> None:
        wait_bound(port, "tcp")
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", retries=3)
        try:
            send_frames(conn, frames)
            time.sleep(0.2)
        finally:
            conn.close()

    sender = Sender(send)
    sender.start()
    res = replay(f"tcpin:127.0.0.1:{port}", airframe=setup["profile"])
    sender.join(5.0)
    assert sender.error is None
    check_replay(res, frames, exact=True)  # a stream: nothing lost


def test_replay_from_tcp_client(setup: dict[str, Any], short_silence: None) -> None:
    """The vehicle side (e.g. SITL) listens, the replay connects (tcp:)."""
    frames = setup["frames"]
    port = free_port(socket.SOCK_STREAM)
    server = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}")

    def send() -> None:
        try:
            end = time.monotonic() + 5.0
            while server.port is None:  # accept the replay's connection
                server.recv()
                if time.monotonic() > end:
                    raise TimeoutError("the replay never connected")
                time.sleep(0.01)
            send_frames(server, frames)
            time.sleep(0.2)
        finally:
            server.close()

    sender = Sender(send)
    sender.start()
    res = replay(f"tcp:127.0.0.1:{port}", airframe=setup["profile"])
    sender.join(5.0)
    assert sender.error is None
    check_replay(res, frames, exact=True)


def test_read_connection_stops_at_max_messages_and_counts(setup: dict[str, Any]) -> None:
    frames = setup["frames"]
    port = free_port(socket.SOCK_DGRAM)

    def send() -> None:
        wait_bound(port, "udp")
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}")
        try:
            conn.write(b"not a frame")  # (one starting with a magic byte would eat the next datagram)
            send_frames(conn, frames[:200])
        finally:
            conn.close()

    sender = Sender(send)
    sender.start()
    stats = ReadStats()
    got = list(read_connection(f"udpin:127.0.0.1:{port}", stats, timeout_s=SILENCE_S, max_messages=50))
    sender.join(5.0)
    assert sender.error is None
    assert len(got) == 50 and stats.records == 50
    assert stats.bad_crc == 1
    now = time.time()
    assert all(abs(t - now) < 30.0 for t, _ in got)  # receive (wall) time, not a log time
    assert got[0][1].get_type() == "HEARTBEAT"


def test_silent_source_ends_after_the_timeout() -> None:
    port = free_port(socket.SOCK_DGRAM)
    t0 = time.monotonic()
    assert list(read_connection(f"udpin:127.0.0.1:{port}", timeout_s=0.3)) == []
    assert 0.25 <= time.monotonic() - t0 < 3.0
