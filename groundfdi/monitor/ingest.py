"""What a link lets in, decided from the frame's header before anything is parsed.

A datagram from a MAVLink sender on UDP is one frame, or a few whole frames back to back.
``frame_spans`` finds them from their headers alone (the magic byte 0xFD/0xFE at the start,
the payload length, MAVLink 2's incompat flags): a datagram they do not tile exactly is junk,
counted once and dropped without parsing. Each frame is then checked, cheapest first, and
counted in exactly one class of ``LinkCounters``:

1. ``foreign``: its system id is not admitted (``Admission``: when the monitor config names
   aircraft and does not adopt strangers; a stranger's unknown message id is foreign too);
2. ``unsigned_dropped``: signing is required and the frame is not signed;
3. ``unknown_msgid``: a message id this dialect does not know (its CRC cannot be checked);
4. ``duplicate``: the same message id, sequence number and payload as one of the last packets of
   that component on this link (``aircraft.RecentPackets``, the aircraft's own rule; not applied
   to signed frames, whose replays the signature check catches);
5. ``bad_crc``: pymavlink's decode refuses it (CRC, or a payload it cannot unpack);
6. ``bad_signature_dropped``, ``replayed_dropped``, ``stale_dropped``: ``signing.SignatureCheck``;
7. else ``messages``: accepted and handed to the monitor.

So for datagrams of one frame each, ``datagrams == messages + dropped``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

#: a stranger's frames let through to the router per second, HEARTBEATs and others each (so it
#: can be listed, and a ground station not in ``gcs_sysids`` learned from its HEARTBEAT)
STRANGER_SAMPLE_S = 1.0
_V2_HEADER = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
_V1_HEADER = 6  # magic, len, seq, sysid, compid, msgid
KNOWN_MSGIDS = frozenset(mavlink2.mavlink_map)
#: message id -> known, as a table (``prefilter``: a lookup per datagram, cheaper than ``np.isin``'s sort)
_KNOWN = np.zeros(max(KNOWN_MSGIDS) + 2, dtype=bool)
_KNOWN[sorted(KNOWN_MSGIDS)] = True
_CRC_EXTRA = {k: v.crc_extra for k, v in mavlink2.mavlink_map.items()}

#: the drop classes in the order they are checked, with the short names shown on screen
DROP_CLASSES = (("junk", "junk"), ("foreign", "foreign"), ("unsigned_dropped", "unsigned"),
                ("unknown_msgid", "unknown id"), ("duplicate", "dup"), ("bad_crc", "bad CRC"),
                ("bad_signature_dropped", "bad sig"), ("replayed_dropped", "replayed"),
                ("stale_dropped", "stale"))


@dataclass
class LinkCounters:
    """What a link has received, and why it dropped what it dropped (one class per frame)."""

    datagrams: int = 0  # datagrams (UDP) or chunks (TCP, serial) received
    bytes: int = 0
    messages: int = 0  # accepted and handed to the router
    junk: int = 0  # not a whole number of frames (UDP), or bytes the stream parser skipped
    foreign: int = 0  # a system id not admitted
    unsigned_dropped: int = 0
    unknown_msgid: int = 0
    duplicate: int = 0
    bad_crc: int = 0
    bad_signature_dropped: int = 0
    replayed_dropped: int = 0  # signed with our key, timestamp not newer than its stream's
    stale_dropped: int = 0  # signed with our key, a new stream over a minute behind the link
    sent: int = 0
    send_errors: int = 0
    reader_errors: int = 0  # exceptions downstream of the reader (a bug), the datagram counted already
    by_sysid: dict[int, int] = field(default_factory=dict)

    @property
    def dropped(self) -> int:
        return sum(getattr(self, k) for k, _ in DROP_CLASSES)

    def summary(self) -> str:
        """One compact line: ``20414 msgs, dropped 1623749: junk 1602 000, bad CRC 21 749``."""
        drops = [f"{label} {getattr(self, k)}" for k, label in DROP_CLASSES if getattr(self, k)]
        return f"{self.messages} msgs" + (f", dropped {self.dropped}: " + ", ".join(drops) if drops else "")


def frame_len(data: bytes | bytearray, i: int) -> int:
    """Length of the frame whose header starts at ``data[i]``; 0 if there is none (no magic byte,
    a header cut short, MAVLink 2 incompat flags other than signed). ``prefilter`` is the same
    rule on a batch."""
    m = data[i]
    if m == 0xFD:
        if len(data) - i < _V2_HEADER or data[i + 2] & ~mavlink2.MAVLINK_IFLAG_SIGNED:
            return 0
        return 12 + data[i + 1] + (13 if data[i + 2] else 0)
    if m == 0xFE:
        return 8 + data[i + 1] if len(data) - i >= _V1_HEADER else 0
    return 0


def frame_spans(data: bytes) -> list[tuple[int, int]] | None:
    """(start, end) of each frame of a datagram of several whole frames; None: it is junk."""
    n = len(data)
    out, i = [], 0
    while i < n:
        fl = frame_len(data, i)
        if fl <= 0 or i + fl > n:
            return None
        out.append((i, i + fl))
        i += fl
    return out


def crc_ok(frame: bytes, msgid: int) -> bool:
    """The frame's CRC (MAVLink's CRC-16/MCRF4XX over header and payload, then the message's
    CRC_EXTRA; pymavlink's ``x25crc``), checked before pymavlink builds the message: a flood of bad
    CRCs costs a checksum each, not a failed decode."""
    end = len(frame) - (13 if frame[0] == 0xFD and frame[2] else 0) - 2
    crc = mavlink2.x25crc(frame[1:end])
    crc.accumulate(bytes((_CRC_EXTRA[msgid],)))
    return crc.crc == frame[end] | frame[end + 1] << 8


def header(frame: bytes) -> tuple[int, int, int, int, bool, bytes]:
    """(system id, component id, sequence, message id, signed, payload) from a frame's header."""
    if frame[0] == 0xFD:
        return (frame[5], frame[6], frame[4], frame[7] | frame[8] << 8 | frame[9] << 16, bool(frame[2]),
                frame[10:10 + frame[1]])
    return frame[3], frame[4], frame[2], frame[5], False, frame[6:6 + frame[1]]


class Admission:
    """The system-id allow-list of a monitor whose config names its aircraft and does not adopt
    strangers: the named aircraft, the ground stations (``gcs_sysids``, our own system id, and
    those the router learns from their HEARTBEAT: ``ground`` is the router's live set) pass.
    A system id the router has already listed as not diagnosed (``decided``) is dropped, and so
    is a stranger's message id this dialect does not know. Any other gets
    ``STRANGER_SAMPLE_S``-spaced samples through, one HEARTBEAT and one other frame, so the router
    can list it (or learn it is a ground station) without parsing a flood of it."""

    def __init__(self, allowed: Iterable[int], ground: set[int], decided: Mapping[int, Any]) -> None:
        self.allowed = frozenset(allowed)
        self.ground = ground
        self.decided = decided
        self._next_heartbeat = [-math.inf] * 256
        self._next_other = [-math.inf] * 256
        self._admitted = np.zeros(256, dtype=bool)
        self._decided = np.zeros(256, dtype=bool)
        self._table_n = (-1, -1)

    def tables(self) -> tuple[np.ndarray, np.ndarray]:
        """(admitted, decided) as 256-entry masks of system ids (for ``prefilter``)."""
        n = (len(self.ground), len(self.decided))
        if n != self._table_n:
            self._admitted[:] = False
            self._admitted[[s for s in (*self.allowed, *self.ground) if 0 <= s < 256]] = True
            self._decided[:] = False
            self._decided[[s for s in self.decided if 0 <= s < 256]] = True
            self._decided &= ~self._admitted
            self._table_n = n
        return self._admitted, self._decided

    def __call__(self, sysid: int, msgid: int, t: float) -> bool:
        if sysid in self.allowed or sysid in self.ground:
            return True
        if sysid in self.decided or msgid not in KNOWN_MSGIDS:
            return False
        nxt = self._next_heartbeat if msgid == 0 else self._next_other
        if t < nxt[sysid]:
            return False
        nxt[sysid] = t + STRANGER_SAMPLE_S
        return True


def prefilter(heads: np.ndarray, lens: np.ndarray, admission: Admission | None
              ) -> tuple[np.ndarray, int, int]:
    """``frame_len`` and the sure part of ``Admission`` on a batch of datagrams: ``heads`` their
    first ten bytes (k x 10 uint8), ``lens`` their lengths. Returns (the indices to check one by
    one, how many are junk, how many are foreign: one frame of a system id already listed as not
    diagnosed, or of a stranger with a message id nobody knows)."""
    m, plen, flags = heads[:, 0], heads[:, 1].astype(np.int64), heads[:, 2]
    v2 = (m == 0xFD) & (lens >= _V2_HEADER) & ((flags & ~np.uint8(mavlink2.MAVLINK_IFLAG_SIGNED)) == 0)
    v1 = (m == 0xFE) & (lens >= _V1_HEADER)
    flen = np.where(v2, 12 + plen + 13 * flags.astype(np.int64), np.where(v1, 8 + plen, 0))
    framed = (v2 | v1) & (flen <= lens)
    junk = int(len(lens) - np.count_nonzero(framed))
    if admission is None:
        return np.flatnonzero(framed), junk, 0
    admitted, decided = admission.tables()
    sysid = np.where(v2, heads[:, 5], heads[:, 3])
    h = heads.astype(np.int64)
    msgid = np.where(v2, h[:, 7] | h[:, 8] << 8 | h[:, 9] << 16, h[:, 5])
    known = _KNOWN[np.minimum(msgid, len(_KNOWN) - 1)]
    foreign = framed & (flen == lens) & ~admitted[sysid] & (decided[sysid] | ~known)
    return np.flatnonzero(framed & ~foreign), junk, int(np.count_nonzero(foreign))
