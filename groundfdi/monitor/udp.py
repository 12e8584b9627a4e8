"""UDP sockets of the live monitor (receive with kernel timestamps, send to ground stations) and
the link URLs it accepts."""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import socket
import struct
import sys
import time
from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING, Any

from .ingest import prefilter
from .mmsg import MmsgReader

if TYPE_CHECKING:
    from .links import Link

#: receive buffer asked for: about half a second of the heaviest flood measured on the loopback
#: (``benchmarks/monitor_flood.py``: ~150 000 datagrams/s from one process; a small datagram
#: takes ~830 bytes of buffer), or minutes of a 50 Hz fleet catching up. Linux caps SO_RCVBUF at
#: net.core.rmem_max (SO_RCVBUFFORCE goes beyond with CAP_NET_ADMIN) and reports twice what it
#: keeps; ``_UdpSocket.rcvbuf`` is what it granted.
UDP_RCVBUF = 64 << 20
_SO_TIMESTAMPNS = 35  # Linux SO_TIMESTAMPNS(_OLD) == SCM_TIMESTAMPNS; Python does not export it
_TIMESPEC = struct.Struct("@qq")
_CMSG_SPACE = socket.CMSG_SPACE(_TIMESPEC.size)

DRAIN_MAX = 1024  # datagrams read per wake-up of a UDP link before the loop runs other work
#: recvmmsg batches per wake-up (``_drain_batch``): the socket is emptied before the pipelines
#: run, so a flood is dropped here in bulk and not by the kernel along with the aircraft's packets
DRAIN_BATCHES = 16
_SO_RCVBUFFORCE = 33  # Linux
BURST = 8  # datagrams waiting in one wake-up that make it a burst (see ``Link.burst``)
Address = Any  # a (host, port) tuple for UDP, None for stream links


class _UdpSocket:
    """A non-blocking UDP socket read by a loop reader that drains up to ``DRAIN_MAX``
    datagrams per wake-up (half the per-datagram cost of an asyncio datagram transport,
    which does one ``recvfrom`` per selector round)."""

    def __init__(self, link: Link, loop: asyncio.AbstractEventLoop, local: tuple[str, int],
                 remote: tuple[str, int] | None = None) -> None:
        self.link = link
        self.loop = loop
        self.remote = remote
        self.sock = socket.socket(socket.AF_INET6 if ":" in local[0] else socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        with contextlib.suppress(OSError):  # room for bursts (a radio catching up, a flood)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF)
        if self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) < UDP_RCVBUF:
            with contextlib.suppress(OSError):  # beyond rmem_max: only with CAP_NET_ADMIN
                self.sock.setsockopt(socket.SOL_SOCKET, _SO_RCVBUFFORCE, UDP_RCVBUF)
        #: bytes of receive buffer the kernel granted (Linux: twice what it keeps for data)
        self.rcvbuf = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        try:
            self.sock.bind(local)
        except OSError:
            self.sock.close()
            raise
        self.sockname = self.sock.getsockname()
        # the kernel's receive time stamps each datagram (Linux), so time spent queued in the
        # socket while the loop was busy counts as latency, and recv_t is when it arrived
        self.kernel_ts = False
        if sys.platform == "linux" and link.clock is time.time:
            with contextlib.suppress(OSError):
                self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.kernel_ts = True
        self.batch = MmsgReader(self.sock.fileno()) if MmsgReader.available() else None
        loop.add_reader(self.sock.fileno(), self._drain_batch if self.batch is not None else self._drain)

    def _drain_batch(self) -> None:
        """``recvmmsg`` batches of up to ``mmsg.BATCH`` datagrams until the socket is empty (at
        most ``DRAIN_BATCHES``); per batch the header checks on the whole batch at once
        (``ingest.prefilter``), then the datagrams that may hold an admitted frame one by one."""
        assert self.batch is not None
        for _ in range(DRAIN_BATCHES):
            if self._one_batch() < self.batch.n:
                return

    def _one_batch(self) -> int:
        link = self.link
        r = self.batch
        assert r is not None
        try:
            k = r.receive()
        except OSError:  # ICMP port unreachable from a udpout peer that is not up yet
            link.counters.send_errors += 1
            return 0
        if not k:
            return 0
        link.burst = k > BURST  # the loop is behind: queue for the aircraft workers
        lens = r.lengths(k)
        now = link.clock()
        ts = r.times(k, now).tolist() if self.kernel_ts else None
        c = link.counters
        if k > BURST:  # the header checks on the batch at once (a flood); a few go one by one
            idx, junk, foreign = prefilter(r.bytes2d[:k, :10], lens, link.admission)
            c.datagrams += k - len(idx)
            c.bytes += int(lens.sum() - lens[idx].sum())
            c.junk += junk
            c.foreign += foreign
            todo = idx.tolist()
        else:  # (numpy's fixed cost per call is more than the same checks in feed_datagram)
            todo = list(range(k))
        n = lens.tolist()
        for i in todo:
            try:
                link.feed_datagram(r.datagram(i, n[i]), r.address(i), ts[i] if ts is not None else now)
            except Exception:  # a bug downstream must not stop the link reading
                c.reader_errors += 1
        return k

    def _drain(self) -> None:
        link = self.link
        clock = link.clock
        kernel_ts = self.kernel_ts
        recvmsg = self.sock.recvmsg
        recv = self.sock.recvfrom
        link.burst = False
        for i in range(DRAIN_MAX):
            if i == BURST:
                link.burst = True  # the loop is behind: queue for the aircraft workers, drain the socket first
            try:
                if kernel_ts:
                    data, anc, _flags, addr = recvmsg(65536, _CMSG_SPACE)
                    t = clock()
                    for level, kind, cdata in anc:
                        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(cdata) >= 16:
                            sec, nsec = _TIMESPEC.unpack_from(cdata)
                            t = sec + nsec * 1e-9
                else:
                    data, addr = recv(65536)
                    t = clock()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from a udpout peer that is not up yet
                link.counters.send_errors += 1
                return
            try:
                link.feed_datagram(data, addr, t)
            except Exception:  # a bug downstream must not stop the link reading
                link.counters.reader_errors += 1

    def sendto(self, data: bytes, addr: Address = None) -> None:
        try:
            self.sock.sendto(data, addr or self.remote)
        except (BlockingIOError, InterruptedError):
            self.link.counters.send_errors += 1

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.loop.remove_reader(self.sock.fileno())
        self.sock.close()


class UdpOut:
    """A send-only MAVLink output (``--statustext-out udpout:HOST:PORT`` or
    ``udp:HOST:PORT``): a datagram endpoint that never reads into the router."""

    def __init__(self, url: str) -> None:
        kind, self.host, self.port, _ = parse_url(url)
        if kind not in ("udpout", "udpin"):
            raise ValueError(f"{url}: --statustext-out takes udpout:HOST:PORT")
        self.url = url
        self._transport: Any = None
        self.sent = 0
        self.errors = 0

    async def open(self) -> None:
        await open_naming_url(self.url, self._open)

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        local = "127.0.0.1" if is_loopback(self.host) else "0.0.0.0"
        self._transport, _ = await loop.create_datagram_endpoint(
            asyncio.DatagramProtocol, local_addr=(local, 0), remote_addr=(self.host, self.port))

    def send(self, data: bytes) -> int:
        if self._transport is None:
            return 0
        try:
            self._transport.sendto(data)
        except OSError:
            self.errors += 1
            return 0
        self.sent += 1
        return 1

    async def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


# ---------------------------------------------------------------------- helpers


async def open_naming_url(url: str, opener: Callable[[], Awaitable[None]]) -> None:
    """Run ``opener``; an OSError (a port in use, a refused connection, a serial device that is
    not there) comes out naming ``url``."""
    try:
        await opener()
    except OSError as e:
        raise OSError(e.errno, f"{url}: {e.strerror or e}") from None


def parse_url(url: str) -> tuple[str, str, int, int]:
    """(kind, host, port, baud) of a link URL; kind is udpin/udpout/tcp/tcpin/serial."""
    for prefix, kind in (("udpin:", "udpin"), ("udp:", "udpin"), ("udpout:", "udpout"),
                         ("tcpin:", "tcpin"), ("tcp:", "tcp")):
        if url.startswith(prefix):
            rest = url[len(prefix):]
            host, _, port = rest.rpartition(":")
            if not port.isdigit() or not host:
                raise ValueError(f"{url}: expected {prefix}HOST:PORT")
            if int(port) > 65535:
                raise ValueError(f"{url}: port {port} out of range (0-65535)")
            if host.startswith("[") and host.endswith("]"):  # an IPv6 address: udpin:[::1]:14550
                host = host[1:-1]
            return kind, host, int(port), 0
    if url.startswith(("udpbcast:", "wsserver:")):
        raise ValueError(f"{url}: unsupported link type")
    path, _, baud = url.partition(",")
    if not path:
        raise ValueError(f"{url}: empty link URL")
    if ":" in path and not path.startswith("/"):
        raise ValueError(f"{url}: unknown link type {path.split(':')[0]!r} (expected udpin:, udpout:, tcp:, "
                         "tcpin: or a serial device path)")
    return "serial", path, 0, int(baud) if baud.isdigit() else 0


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
        except OSError:
            return False
