"""MAVLink links of the live monitor: asyncio transports feeding pymavlink's parser.

A ``Link`` owns one pymavlink ``MAVLink`` parser, its signature check, its
counters, and the addresses it has heard each system id from, so a reply
(STATUSTEXT, HEARTBEAT) goes back the way the aircraft came in. Reading never
blocks the event loop:

- ``udpin:HOST:PORT`` (alias ``udp:``): listen on a UDP port;
- ``udpout:HOST:PORT``: send to a UDP peer (a router's output), receive its replies;
- ``tcp:HOST:PORT``: connect to a TCP server (asyncio stream);
- ``tcpin:HOST:PORT``: listen for TCP clients (each with its own parser state;
  replies go to every connected client);
- anything else (``/dev/ttyUSB0`` or ``/dev/ttyUSB0,57600``): a serial port read by
  pymavlink's connection in a thread, handing bytes to the loop.

Every UDP datagram is taken on its own: it must be one frame or several whole
ones, found from their headers before anything is parsed (``ingest``); anything
else is junk, counted once, so junk from one sender can never swallow the next
sender's frame. Each frame is then checked cheapest first (system-id allow-list,
signing required, message id, duplicate, CRC, signature) and counted in exactly
one class of ``LinkCounters``. A listener binds to loopback unless ``allow_remote``.

Signing (MAVLink 2): with a key, pymavlink decodes without it (CRC only) and every
signed packet is checked by ``signing.SignatureCheck``: signature first, then the
stream's timestamp, so a forged frame cannot move the state. A wrong signature, a
replayed timestamp or a stale new stream is dropped and counted; with
``require_signing``, unsigned packets are dropped and counted too. Dropped packets
never reach the router.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..aircraft import RecentPackets
from .ingest import KNOWN_MSGIDS, Admission, LinkCounters, crc_ok, frame_len, frame_spans, header
from .signing import SignatureCheck, Verdict, frame_timestamp
from .udp import Address, _UdpSocket, is_loopback, open_naming_url, parse_url

TCP_RETRY_MAX_S = 10.0  # a tcp link whose server went away is tried again at most this far apart

#: called for every accepted message: (link, sender address, message, receive unix time)
MessageHandler = Callable[["Link", Address, Any, float], None]
#: instead, for a sharded monitor: (link, sender address, frame bytes, system id, receive unix time)
FrameHandler = Callable[["Link", Address, bytes, int, float], None]
__all__ = ["FrameHandler", "Link", "LinkCounters", "MessageHandler"]


class Link:
    """One MAVLink link (see the module docstring for the URL forms)."""

    def __init__(self, url: str, on_message: MessageHandler, *, signing_key: bytes | None = None,
                 require_signing: bool = False, allow_remote: bool = False,
                 clock: Callable[[], float] = time.time, admission: Admission | None = None,
                 on_frame: FrameHandler | None = None) -> None:
        self.url = url
        self.kind, self.host, self.port, self.baud = parse_url(url)
        if self.kind in ("udpin", "tcpin") and not allow_remote and not is_loopback(self.host):
            raise ValueError(f"{url}: listening on a non-loopback address needs --allow-remote")
        self.on_message = on_message
        #: set (``shard``): accepted frames go out unparsed, the worker processes parse them
        self.on_frame = on_frame
        self.require_signing = require_signing and signing_key is not None
        self.signing = signing_key is not None
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.signature = SignatureCheck(signing_key) if signing_key is not None else None
        self.counters = LinkCounters()
        self.admission = admission  # the system-id allow-list checked before parsing (None: all)
        self._recent: dict[tuple[int, int], RecentPackets] = {}  # (sysid, compid) -> last packets
        self.peers: dict[int, Address] = {}  # sysid -> last address heard from (UDP)
        self.clock = clock
        self._transport: Any = None
        self._writer: asyncio.StreamWriter | None = None
        self._server: asyncio.AbstractServer | None = None
        self._clients: dict[asyncio.StreamWriter, mavlink2.MAVLink] = {}
        self._tasks: list[asyncio.Task[Any]] = []
        self._serial: Any = None
        self._thread: threading.Thread | None = None
        self._closing = False
        self.state = ""  # what is wrong with the link, for the operator ("" = nothing)
        self.reconnects = 0  # a tcp link connected again after the server closed it
        self.local_address: Address = None
        #: set while the reader drains a burst (more than ``BURST`` datagrams waiting): the
        #: monitor then queues messages for the aircraft workers instead of handling them inline
        self.burst = False

    # ------------------------------------------------------------------ open/close
    async def open(self) -> None:
        await open_naming_url(self.url, self._open)

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        if self.kind == "udpin":
            self._transport = _UdpSocket(self, loop, (self.host, self.port))
        elif self.kind == "udpout":
            local = "127.0.0.1" if is_loopback(self.host) else "0.0.0.0"
            self._transport = _UdpSocket(self, loop, (local, 0), remote=(self.host, self.port))
        elif self.kind == "tcp":
            reader, self._writer = await asyncio.open_connection(self.host, self.port)
            self._tasks.append(asyncio.create_task(self._read_stream(reader)))
        elif self.kind == "tcpin":
            self._server = await asyncio.start_server(self._serve_client, self.host, self.port)
            self.local_address = self._server.sockets[0].getsockname()[:2]
        else:
            self._open_serial(loop)
        if self._transport is not None:
            self.local_address = self._transport.sockname

    def _open_serial(self, loop: asyncio.AbstractEventLoop) -> None:
        from pymavlink import mavutil

        self._serial = mavutil.mavlink_connection(self.host, baud=self.baud or 57600)

        def reader() -> None:
            while not self._closing:
                try:
                    data = self._serial.recv(4096)
                except Exception:  # the port went away: stop reading, the dashboard shows it
                    break
                if data:
                    loop.call_soon_threadsafe(self.feed_stream, bytes(data), self.clock())
                else:
                    time.sleep(0.005)

        self._thread = threading.Thread(target=reader, name=f"serial {self.host}", daemon=True)
        self._thread.start()

    async def _serve_client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """One TCP client of a ``tcpin`` link: its own parser, so two clients' byte
        streams never mix inside one frame."""
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        self._clients[writer] = parser
        try:
            while not self._closing:
                data = await reader.read(65536)
                if not data:
                    break
                shared, self.parser = self.parser, parser
                try:
                    self.feed_stream(data, self.clock())
                finally:
                    self.parser = shared
        except (ConnectionError, asyncio.CancelledError):
            pass
        finally:
            self._clients.pop(writer, None)
            writer.close()

    async def _read_stream(self, reader: asyncio.StreamReader) -> None:
        """Read a ``tcp`` link; when the server closes it (or it fails), say so in ``state`` and
        connect again, backing off from 1 s to ``TCP_RETRY_MAX_S``, until the link is closed."""
        wait = 1.0
        while not self._closing:
            try:
                while True:
                    data = await reader.read(65536)
                    if not data:
                        break
                    self.feed_stream(data, self.clock())
            except ConnectionError:
                pass
            if self._writer is not None:
                self._writer.close()
                self._writer = None
            while not self._closing:
                self.state = "closed by the peer, reconnecting"
                await asyncio.sleep(wait)
                try:
                    reader, self._writer = await asyncio.open_connection(self.host, self.port)
                except OSError:
                    wait = min(2.0 * wait, TCP_RETRY_MAX_S)
                    continue
                self.state = ""
                self.reconnects += 1
                wait = 1.0
                break

    async def close(self) -> None:
        self._closing = True
        for t in self._tasks:
            t.cancel()
        if self._transport is not None:
            self._transport.close()
        if self._writer is not None:
            self._writer.close()
        if self._server is not None:
            for w in list(self._clients):
                w.close()
            self._server.close()
        if self._serial is not None:
            if self._thread is not None:
                self._thread.join(timeout=1.0)
            self._serial.close()

    # ------------------------------------------------------------------ receive
    def feed_datagram(self, data: bytes, addr: Address, recv_t: float) -> None:
        """One UDP datagram: one frame or several whole ones, each checked from its header before
        it is parsed and counted in one class (``ingest``); anything else is junk, counted once."""
        c = self.counters
        c.datagrams += 1
        n = len(data)
        c.bytes += n
        flen = frame_len(data, 0) if n else 0
        if flen == n and n:  # the usual datagram: exactly one frame
            self._frame(data, addr, recv_t)
            return
        spans = frame_spans(data) if 0 < flen < n else None
        if spans is None:
            c.junk += 1
            return
        for a, b in spans:
            self._frame(data[a:b], addr, recv_t)

    def _frame(self, frame: bytes, addr: Address, recv_t: float) -> None:
        c = self.counters
        sysid, compid, seq, msgid, signed, payload = header(frame)
        if self.admission is not None and not self.admission(sysid, msgid, recv_t):
            c.foreign += 1
            return
        if self.require_signing and not signed:
            c.unsigned_dropped += 1
            return
        if msgid not in KNOWN_MSGIDS:
            c.unknown_msgid += 1
            return
        dedup = not (signed and self.signature is not None)
        key = (msgid, seq, payload)
        recent = self._recent.get((sysid, compid))  # made on the first accepted frame: junk makes none
        if dedup and recent is not None and recent.seen_before(key):
            c.duplicate += 1
            return
        if not crc_ok(frame, msgid):
            c.bad_crc += 1
            return
        if self.on_frame is not None:  # sharded: the worker parses it (a payload pymavlink refuses
            # after a good CRC is counted there, in ``handle_errors``)
            if signed and self.signature is not None and not self._verified(None, frame, sysid, compid):
                return
            if dedup:
                if recent is None:
                    recent = self._recent[(sysid, compid)] = RecentPackets()
                recent.add(key)
            self._count(sysid, addr)
            self.on_frame(self, addr, frame, sysid, recv_t)
            return
        try:
            m = self.parser.decode(bytearray(frame))
        except Exception:  # struct errors and the like from a malformed payload
            c.bad_crc += 1
            return
        if m is None or m.get_type() == "BAD_DATA":
            c.bad_crc += 1
            return
        if signed and self.signature is not None and not self._verified(m, frame, sysid, compid):
            return
        if dedup:
            if recent is None:
                recent = self._recent[(sysid, compid)] = RecentPackets()
            recent.add(key)
        self._deliver(m, addr, recv_t)

    def feed_stream(self, data: bytes, recv_t: float) -> None:
        """Parse a chunk of a byte stream (TCP, serial): frames may span chunks."""
        c = self.counters
        c.datagrams += 1
        c.bytes += len(data)
        self._parse(data, None, recv_t)

    def _parse(self, data: bytes, addr: Address, recv_t: float) -> None:
        try:
            msgs = self.parser.parse_buffer(data)
        except Exception:  # robust parsing should not raise; never let a packet kill the link
            self.counters.junk += 1
            _reset_parser(self.parser)
            return
        if not msgs:
            return
        for m in msgs:
            if self._accept_parsed(m, recv_t):
                self._deliver(m, addr, recv_t)

    def _deliver(self, m: Any, addr: Address, recv_t: float) -> None:
        sysid = m.get_srcSystem()
        self._count(sysid, addr)
        if self.on_frame is not None:
            self.on_frame(self, addr, bytes(m.get_msgbuf()), sysid, recv_t)
        else:
            self.on_message(self, addr, m, recv_t)

    def _count(self, sysid: int, addr: Address) -> None:
        c = self.counters
        c.messages += 1
        c.by_sysid[sysid] = c.by_sysid.get(sysid, 0) + 1
        if addr is not None:
            self.peers[sysid] = addr

    def _accept_parsed(self, m: Any, recv_t: float) -> bool:
        """The checks of ``_frame`` for a message the stream parser already decoded."""
        c = self.counters
        mtype = m.get_type()
        if mtype == "BAD_DATA":
            c.junk += 1
            return False
        if mtype.startswith("UNKNOWN"):
            c.unknown_msgid += 1
            return False
        buf = m.get_msgbuf()
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        if self.admission is not None and not self.admission(sysid, m.get_msgId(), recv_t):
            c.foreign += 1
            return False
        signed = _is_signed(buf)
        if self.require_signing and not signed:
            c.unsigned_dropped += 1
            return False
        return not (signed and self.signature is not None) or self._verified(m, buf, sysid, compid)

    def _verified(self, m: Any, buf: Any, sysid: int, compid: int) -> bool:
        """A signed frame through ``SignatureCheck`` (signature first, then its stream's timestamp)."""
        assert self.signature is not None
        verdict = self.signature.check(buf, sysid, compid)
        if verdict is Verdict.OK:
            if m is None:  # not parsed here (sharded)
                return True
            m._signed = True  # pymavlink decoded without the key; the check above is ours
            m._link_id = frame_timestamp(buf)[0]
            return True
        c = self.counters
        if verdict is Verdict.BAD_SIGNATURE:
            c.bad_signature_dropped += 1
        elif verdict is Verdict.REPLAYED:
            c.replayed_dropped += 1
        else:
            c.stale_dropped += 1
        return False

    # ------------------------------------------------------------------ send
    def send(self, data: bytes, sysid: int | None = None) -> int:
        """Send ``data`` on this link: to the address ``sysid`` was heard from, or to every
        known peer (UDP listener), or down the stream. Returns the number of sends."""
        n = 0
        try:
            if self.kind == "udpin":
                if self._transport is None:
                    return 0
                addrs = [self.peers[sysid]] if sysid in self.peers else (
                    [] if sysid is not None else list(dict.fromkeys(self.peers.values())))
                for a in addrs:
                    self._transport.sendto(data, a)
                    n += 1
            elif self.kind == "udpout":
                if self._transport is not None:
                    self._transport.sendto(data)
                    n = 1
            elif self.kind == "tcp":
                if self._writer is not None and not self._writer.is_closing():
                    self._writer.write(data)
                    n = 1
            elif self.kind == "tcpin":
                for w in list(self._clients):
                    w.write(data)
                    n += 1
            elif self._serial is not None:
                self._serial.write(data)
                n = 1
        except OSError:
            self.counters.send_errors += 1
            return 0
        self.counters.sent += n
        return n

    @property
    def rcvbuf(self) -> int:
        """Bytes of receive buffer the kernel granted (UDP links; 0 for others)."""
        return int(getattr(self._transport, "rcvbuf", 0))

    def describe(self) -> str:
        if self.local_address and self.kind in ("udpin", "tcpin"):
            return f"{self.kind}:{self.local_address[0]}:{self.local_address[1]}"
        return f"{self.url} ({self.state})" if self.state else self.url


def _is_signed(buf: Any) -> bool:
    return bool(buf) and len(buf) > 2 and buf[0] == 0xFD and bool(buf[2] & mavlink2.MAVLINK_IFLAG_SIGNED)


def _reset_parser(p: mavlink2.MAVLink) -> None:
    p.buf = bytearray()
    p.buf_index = 0
    p.expected_length = mavlink2.HEADER_LEN_V1 + 2
