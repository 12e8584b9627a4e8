"""What a flood on the monitor's UDP port is made of (the flood test and
``benchmarks/monitor_flood.py``): random bytes and malformed MAVLink made from a real
flight's frames, and valid-CRC frames of system ids nobody configured."""

from __future__ import annotations

import random
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

#: the flooder process: sends the pool (``<H`` length-prefixed datagrams in argv[1]) to
#: 127.0.0.1:argv[2], argv[3] datagrams in all (0: until argv[6] exists), spread over argv[4] s
#: (0: as fast as the loopback takes them); writes how many it sent and in how long to argv[5]
FLOODER = """
import os, socket, struct, sys, time
data = open(sys.argv[1], "rb").read()
pool, i = [], 0
while i < len(data):
    n = struct.unpack_from("<H", data, i)[0]
    pool.append(data[i + 2:i + 2 + n])
    i += 2 + n
port, total, spread = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
stop = sys.argv[6] if len(sys.argv) > 6 else ""
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
addr = ("127.0.0.1", port)
t0 = time.monotonic()
k = 0
np_ = len(pool)
while total == 0 or k < total:
    try:
        s.sendto(pool[k % np_], addr)
    except OSError:  # ENOBUFS: the loopback is full
        time.sleep(0.0005)
        continue
    k += 1
    if k % 4096 == 0 and stop and os.path.exists(stop):
        break
    if spread and k % 500 == 0:
        ahead = t0 + spread * k / total - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
open(sys.argv[5], "w").write(f"{k} {time.monotonic() - t0:.3f}")
"""


def junk_pool(real: list[bytes], seed: int = 7) -> list[bytes]:
    """Random bytes, and malformed MAVLink: bad CRC, wrong length, truncated, bad
    incompat flags, unknown message ids, MAVLink 1 garbage."""
    rng = random.Random(seed)
    pool: list[bytes] = []
    for _ in range(400):
        pool.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 280))))
    for f in rng.sample(real, 200):
        b = bytearray(f)
        b[rng.randrange(10, len(b))] ^= 0xFF  # corrupt payload or CRC
        pool.append(bytes(b))
        pool.append(bytes(f[: rng.randint(1, len(f) - 1)]))  # truncated
        bad = bytearray(f)
        bad[1] = (bad[1] + rng.randint(1, 50)) & 0xFF  # wrong payload length
        pool.append(bytes(bad))
        flags = bytearray(f)
        flags[2] |= 0x02  # an incompat flag nobody knows
        pool.append(bytes(flags))
    for _ in range(100):
        msgid = rng.randint(60_000, 0xFFFFFF)  # unknown message id, MAVLink 2
        payload = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 40)))
        hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, rng.randint(1, 255), 1, msgid & 0xFFFF,
                          msgid >> 16)
        pool.append(hdr + payload + b"\x00\x00")
        pool.append(bytes([0xFE, rng.randint(0, 255)]) + bytes(rng.getrandbits(8) for _ in range(20)))
    return pool


def foreign_frames(real: list[bytes], sysids: tuple[int, ...] = (42, 77, 201), n: int = 300,
                   seed: int = 8) -> list[bytes]:
    """Valid-CRC copies of real frames from system ids the config does not name."""
    rng = random.Random(seed)
    rd = mavlink2.MAVLink(None)
    out: list[bytes] = []
    writers = {s: mavlink2.MAVLink(None, srcSystem=s, srcComponent=1) for s in sysids}
    for f in rng.sample(real, min(n, len(real))):
        m = rd.decode(bytearray(f))
        out.append(bytes(m.pack(writers[rng.choice(sysids)])))
    return out


def labelled_flood(real: list[bytes], stranger: int = 42, seed: int = 9) -> list[tuple[str, bytes]]:
    """Datagrams whose class is known by construction (the ``LinkCounters`` field each must land
    in on a link whose config names the system id of ``real`` and not ``stranger``): junk (random
    bytes not starting with a magic byte, truncated frames, wrong lengths, unknown incompat flags,
    MAVLink 1 garbage), bad CRC (a payload byte flipped), unknown message ids of the named system,
    and valid frames of ``stranger`` (foreign once the router has listed it)."""
    from groundfdi.monitor.ingest import KNOWN_MSGIDS

    rng = random.Random(seed)
    out: list[tuple[str, bytes]] = []
    for _ in range(300):
        b = bytearray(rng.getrandbits(8) for _ in range(rng.randint(1, 280)))
        b[0] = rng.choice([x for x in range(256) if x not in (0xFD, 0xFE)])
        out.append(("junk", bytes(b)))
    v2 = [f for f in real if f[0] == 0xFD and 0 < f[1] < 200 and not f[2]]
    for f in rng.sample(v2, 150):
        out.append(("junk", f[: rng.randint(1, len(f) - 1)]))
        bad = bytearray(f)
        bad[1] = (bad[1] + rng.randint(1, 50)) & 0xFF
        out.append(("junk", bytes(bad)))
        flags = bytearray(f)
        flags[2] |= 0x02
        out.append(("junk", bytes(flags)))
        crc = bytearray(f)
        crc[10 + rng.randrange(f[1])] ^= 1 << rng.randrange(8)
        out.append(("bad_crc", bytes(crc)))
    sysid = real[0][5]
    for _ in range(60):
        msgid = rng.randint(0x800000, 0xFFFFFF)
        assert msgid not in KNOWN_MSGIDS
        payload = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 40)))
        hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, sysid, 1, msgid & 0xFFFF, msgid >> 16)
        out.append(("unknown_msgid", hdr + payload + b"\x00\x00"))
        n = rng.choice([x for x in range(256) if 8 + x != 22])
        out.append(("junk", bytes([0xFE, n]) + bytes(rng.getrandbits(8) for _ in range(20))))
    out += [("foreign", f) for f in foreign_frames(real, sysids=(stranger,), n=150, seed=seed)]
    return out


def stranger_heartbeat(stranger: int = 42) -> bytes:
    """A fixed-wing HEARTBEAT of ``stranger``: the router lists it at once (not diagnosed)."""
    mav = mavlink2.MAVLink(None, srcSystem=stranger, srcComponent=1)
    return bytes(mavlink2.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(mav))
