"""Linux ``recvmmsg``: up to ``BATCH`` UDP datagrams per system call into fixed buffers, with the
kernel's receive time stamp of each, and the cheap header checks of ``ingest`` done on the whole
batch at once (numpy), so a flood costs a few numpy operations per batch instead of a Python
round per datagram. Only datagrams that may hold a frame of an admitted system id are handed to
``Link.feed_datagram`` one by one; the others are counted (``junk``, ``foreign``) in bulk.

``MmsgReader.available()`` is False off Linux or without ``recvmmsg`` in the C library; the
socket then falls back to one ``recvmsg`` per datagram (``udp._UdpSocket``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import socket
import sys
from typing import Any

import numpy as np

BATCH = 1024  # datagrams per call (the loop runs other work between calls)
SLOT = 4096  # bytes per datagram (MAVLink frames are <= 280 bytes; longer datagrams are junk)
_NAME = 32  # sockaddr_in6 is 28 bytes
_CONTROL = socket.CMSG_SPACE(16) if hasattr(socket, "CMSG_SPACE") else 32  # one struct timespec
_MSG_TRUNC = 0x20
_MSG_DONTWAIT = 0x40
_SO_TIMESTAMPNS = 35


class _Iovec(ctypes.Structure):
    _fields_ = [("base", ctypes.c_void_p), ("len", ctypes.c_size_t)]


class _Msghdr(ctypes.Structure):
    _fields_ = [("name", ctypes.c_void_p), ("namelen", ctypes.c_uint32), ("iov", ctypes.c_void_p),
                ("iovlen", ctypes.c_size_t), ("control", ctypes.c_void_p), ("controllen", ctypes.c_size_t),
                ("flags", ctypes.c_int)]


class _Mmsghdr(ctypes.Structure):
    _fields_ = [("hdr", _Msghdr), ("len", ctypes.c_uint)]


def _libc_recvmmsg() -> Any:
    if sys.platform != "linux":
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.recvmmsg
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_void_p]
    fn.restype = ctypes.c_int
    return fn


_RECVMMSG = _libc_recvmmsg()
_STRIDE = ctypes.sizeof(_Mmsghdr)


class MmsgReader:
    """Fixed buffers for one socket and the batch receive into them."""

    @staticmethod
    def available() -> bool:
        return _RECVMMSG is not None and _STRIDE % 8 == 0

    def __init__(self, fd: int, n: int = BATCH) -> None:
        self.fd = fd
        self.n = n
        self.data = bytearray(n * SLOT)
        self.names = bytearray(n * _NAME)
        self.control = bytearray(n * _CONTROL)
        self._iov = (_Iovec * n)()
        self._msgs = (_Mmsghdr * n)()
        base = ctypes.addressof(ctypes.c_char.from_buffer(self.data))
        nbase = ctypes.addressof(ctypes.c_char.from_buffer(self.names))
        cbase = ctypes.addressof(ctypes.c_char.from_buffer(self.control))
        for i in range(n):
            self._iov[i].base = base + i * SLOT
            self._iov[i].len = SLOT
            h = self._msgs[i].hdr
            h.name, h.namelen = nbase + i * _NAME, _NAME
            h.iov, h.iovlen = ctypes.addressof(self._iov[i]), 1
            h.control, h.controllen = cbase + i * _CONTROL, _CONTROL
        raw = np.frombuffer(self._msgs, dtype=np.uint8).reshape(n, _STRIDE)
        self._u32 = raw.view(np.uint32)  # namelen at [:, 2], len at [:, 14], flags at [:, 12]
        self._u64 = raw.view(np.uint64)  # controllen at [:, 5]
        self.bytes2d = np.frombuffer(self.data, dtype=np.uint8).reshape(n, SLOT)
        self._ctl64 = np.frombuffer(self.control, dtype=np.int64).reshape(n, _CONTROL // 8)
        self._ctl32 = np.frombuffer(self.control, dtype=np.int32).reshape(n, _CONTROL // 4)
        self._view = memoryview(self.data)
        self._addr: dict[bytes, Any] = {}

    def receive(self) -> int:
        """Datagrams received into the buffers (0: none waiting). Raises OSError on errors
        other than "nothing waiting"."""
        self._u32[:, 2] = _NAME  # the kernel overwrites these with each datagram's own
        self._u64[:, 5] = _CONTROL
        k = _RECVMMSG(self.fd, ctypes.addressof(self._msgs), self.n, _MSG_DONTWAIT, None)
        if k < 0:
            e = ctypes.get_errno()
            if e in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR):
                return 0
            raise OSError(e, errno.errorcode.get(e, str(e)))
        return k

    def lengths(self, k: int) -> np.ndarray:
        """Bytes of each datagram; a datagram cut to ``SLOT`` reads as 0 (junk)."""
        lens = self._u32[:k, 14].astype(np.int64)
        lens[(self._u32[:k, 12] & _MSG_TRUNC) != 0] = 0
        return lens

    def times(self, k: int, fallback: float) -> np.ndarray:
        """The kernel's receive time of each datagram (``fallback`` where there is none)."""
        ok = ((self._u64[:k, 5] >= 32) & (self._ctl32[:k, 2] == socket.SOL_SOCKET)
              & (self._ctl32[:k, 3] == _SO_TIMESTAMPNS))
        t = self._ctl64[:k, 2] + self._ctl64[:k, 3] * 1e-9
        return np.where(ok, t, fallback)

    def datagram(self, i: int, n: int) -> bytes:
        return bytes(self._view[i * SLOT:i * SLOT + n])

    def address(self, i: int) -> Any:
        """(host, port) the datagram came from."""
        raw = bytes(self.names[i * _NAME:i * _NAME + min(_NAME, int(self._u32[i, 2]))])
        a = self._addr.get(raw)
        if a is None:
            if len(self._addr) > 4096:
                self._addr.clear()
            fam = int.from_bytes(raw[:2], sys.byteorder)
            port = int.from_bytes(raw[2:4], "big")
            if fam == socket.AF_INET6:
                a = (socket.inet_ntop(socket.AF_INET6, raw[8:24]), port, int.from_bytes(raw[4:8], "big"),
                     int.from_bytes(raw[24:28], sys.byteorder))
            else:
                a = (socket.inet_ntop(socket.AF_INET, raw[4:8]), port)
            self._addr[raw] = a
        return a
