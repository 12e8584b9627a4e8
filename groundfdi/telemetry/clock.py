"""Time from MAVLink's semantics: which field is the vehicle's boot clock, and one aircraft's clock.

Which time field of which message is the boot clock (MAVLink common.xml / ardupilotmega.xml, and
how ArduPilot and PX4 fill them):

- boot clock, drives the time base: ``time_boot_ms`` of every message that has it (ATTITUDE,
  ATTITUDE_QUATERNION, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, SCALED_IMU/2/3,
  SCALED_PRESSURE/2/3, SYSTEM_TIME, ...), and ``time_usec`` of HIGHRES_IMU, RAW_IMU, AOA_SSA,
  ALTITUDE, VIBRATION, ODOMETRY (µs since boot on ArduPilot and PX4; the definition allows UNIX
  time, so a value above 1e15 µs, or 0, is not used);
- never the time base (``NOT_BOOT_CLOCK``): ``time_usec`` of GPS_RAW_INT, GPS2_RAW, GPS_INPUT,
  HIL_GPS (UNIX or GPS time; ArduPilot sends 0 until the GPS has a fix), SYSTEM_TIME's
  ``time_unix_usec``, SERVO_OUTPUT_RAW's uint32 ``time_usec`` (wraps every 71.6 min), WIND_COV and
  ACTUATOR_OUTPUT_STATUS (UNIX or boot, autopilot-dependent);
- no time field (VFR_HUD, RPM, AIRSPEED, WIND, NAV_CONTROLLER_OUTPUT, EFI_STATUS, ESC_TELEMETRY_*):
  receive time minus the offset, as the ones above.

The same table, with the per-autopilot notes, is in docs/telemetry.md.

``BootClock`` keeps one aircraft's boot clock and the offset receive time - boot time, and is robust
to what real links do:

- one wild timestamp (a corrupt field, a record time hours off) never moves the clock: a sample
  disagreeing with it is held as a candidate, and only ``CONFIRM_SAMPLES`` samples of at least
  ``CONFIRM_TYPES`` message types (or ``CONFIRM_SAMPLES_ONE_TYPE`` of one) agreeing with each other
  change it; a sample of the old clock in between discards the candidates;
- a boot clock that went back by more than ``REBOOT_BACK_S``, so confirmed, is a reboot; a receive
  (record) clock that stepped while the boot clock went on is a clock step: the offset is re-based
  at once, nothing is reset;
- a message without a boot clock gets ``recv_t - offset``, but only within ``[last_boot -
  REBOOT_BACK_S, last_boot + lead]`` (lead: ``UNTIMED_LEAD_S`` or twice the timed messages' interval)
  while timed messages flow, and never later than the next timed sample is due (last boot time +
  the longest recent gap between timed samples + 10 ms: in a burst the frames share one receive time but an untimed
  one was sent between its timed neighbours); outside the window the receive clock disagrees
  with the vehicle (a step not yet confirmed, or the first messages after a silence) and the
  sample is dropped (counted), so a stepped record clock cannot put an airspeed sample hours ahead
  of the attitude. After
  ``UNTIMED_ALONE`` untimed messages with no timed one, the untimed ones carry the clock;
- per message type an untimed time never goes back, and when the timed samples show receive
  jitter (latency above the offset by more than ``JITTER_MIN_S``: a busy receiver, a radio) an
  untimed frame is placed on its sender's cadence within what the jitter allows (``Cadence``), so
  what the pipelines see does not depend on when the receiver got round to reading the socket.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

#: boot clock back by more than this (and confirmed) = a reboot; less = an out-of-order packet
REBOOT_BACK_S = 2.0
#: receive-minus-boot offset disagreeing by more than this is a candidate clock step (radio
#: latency jitter is tens of ms; a buffering radio a few hundred)
OFFSET_TOLERANCE_S = 1.0
#: candidates that change the clock: this many samples of at least CONFIRM_TYPES message types ...
CONFIRM_SAMPLES = 3
CONFIRM_TYPES = 2
#: ... or this many of one message type (an aircraft that sends one timed message)
CONFIRM_SAMPLES_ONE_TYPE = 5
#: an untimed sample may lead the last boot-clock sample by this much (a 1 Hz timed stream, latency)
UNTIMED_LEAD_S = 2.0
#: ... plus this (time_boot_ms rounding, sender jitter)
UNTIMED_SLACK_S = 0.01
#: per timed sample, the remembered longest gap between timed samples shrinks by this factor
#: (about 200 samples, seconds at telemetry rates, to forget a slower stream)
GAP_DECAY = 0.995
#: untimed messages in a row with no timed one: the timed stream is absent, untimed ones lead
UNTIMED_ALONE = 50
#: receive jitter: the timed samples' latency above the offset, a decaying maximum (per sample)
JITTER_DECAY = 0.995
#: ... below this (time_boot_ms is rounded to 1 ms; a quiet loopback) untimed frames keep their
#: receive time; above it they are put on their own cadence (``Cadence``)
JITTER_MIN_S = 0.005
#: a message type's interval, learnt per sample with this gain; a gap longer than
#: CADENCE_GAP intervals + CADENCE_SLACK_S starts its cadence again
CADENCE_GAIN = 0.01
CADENCE_GAP = 4.0
CADENCE_SLACK_S = 0.25
#: frames of a type in a row (no gap) before its cadence is used
CADENCE_MIN = 10

_USEC_BOOT = frozenset({"HIGHRES_IMU", "RAW_IMU", "AOA_SSA", "ALTITUDE", "VIBRATION", "ODOMETRY"})
#: time fields that are never the boot clock (documentation, and what ``boot_time`` ignores)
NOT_BOOT_CLOCK = {
    "GPS_RAW_INT": "time_usec", "GPS2_RAW": "time_usec", "GPS_INPUT": "time_usec",
    "HIL_GPS": "time_usec", "SYSTEM_TIME": "time_unix_usec", "SERVO_OUTPUT_RAW": "time_usec",
    "WIND_COV": "time_usec", "ACTUATOR_OUTPUT_STATUS": "time_usec",
}
_UNIX_US = 1e15  # a boot-relative time_usec above this would be 31 years of uptime

_getters: dict[str, Callable[[Any], float | None]] = {}


def _usec(m: Any) -> float | None:
    tu = m.time_usec
    return tu * 1e-6 if 0 < tu < _UNIX_US else None


def _ms(m: Any) -> float | None:
    return m.time_boot_ms * 1e-3


def _none(m: Any) -> None:
    return None


def boot_time(msg: Any) -> float | None:
    """The message's boot-clock time in seconds, or None if it carries none (see the table)."""
    mtype = msg.get_type()
    g = _getters.get(mtype)
    if g is None:
        if mtype in _USEC_BOOT:
            g = _usec
        elif "time_boot_ms" in getattr(msg, "fieldnames", ()):
            g = _ms
        else:
            g = _none
        _getters[mtype] = g
    return g(msg)


OK, DROP, REBOOT = "ok", "drop", "reboot"


@dataclass
class ClockCounters:
    suspect: int = 0  # samples held or dropped because they disagreed with the clock
    steps: int = 0  # receive-clock steps re-based
    forward_jumps: int = 0  # boot-clock jumps ahead of the receive clock, confirmed


@dataclass
class _Candidate:
    mtype: str
    t: float
    off: float


@dataclass
class Cadence:
    """One untimed message type's times: ``stamp`` the last time given, ``raw`` the last receive-
    based time, ``interval`` the sender's interval between two of them."""

    stamp: float
    raw: float
    interval: float = 0.0
    run: int = 0  # frames since the last gap

    def place(self, raw: float, jitter: float) -> float:
        """The time of a frame whose receive-based time is ``raw``, with receive jitter ``jitter``.
        Latency only adds, so the frame was sent in [raw - jitter, raw]; a sender keeps its
        cadence, so it was sent one interval after the last one: the cadence's time clipped to
        that range (which follows the earliest arrivals: the least delayed), once CADENCE_MIN
        frames came without a gap. Never before the last time of its type."""
        d = raw - self.raw
        self.raw = raw
        gap = d > CADENCE_GAP * self.interval + CADENCE_SLACK_S
        self.run = 0 if gap else self.run + 1
        if self.interval <= 0.0:
            self.interval = max(d, 0.0)
        elif not gap:
            self.interval += CADENCE_GAIN * (d - self.interval)
        if self.run < CADENCE_MIN or jitter < JITTER_MIN_S or self.interval <= 0.0:
            t = raw
        else:
            t = min(raw, max(self.stamp + self.interval, raw - jitter))
        self.stamp = max(t, self.stamp)
        return self.stamp


@dataclass
class BootClock:
    """One aircraft's boot clock (see the module docstring)."""

    offset: float | None = None  # recv_t - boot_t
    last_boot: float = -math.inf  # largest boot time accepted
    last_boot_recv: float = math.nan  # receive time of that sample
    untimed_run: int = 0
    timed_interval: float = 0.0  # EWMA of the boot-clock advance per timed sample
    timed_gap: float = 0.0  # the longest recent advance (a slowly decaying maximum)
    counters: ClockCounters = field(default_factory=ClockCounters)
    _back: list[_Candidate] = field(default_factory=list)  # candidates for a reboot
    _ahead: list[_Candidate] = field(default_factory=list)  # candidates for a forward jump
    _step: list[_Candidate] = field(default_factory=list)  # candidates for a receive-clock step
    _cadence: dict[str, Cadence] = field(default_factory=dict)  # untimed message type -> its times
    jitter: float = 0.0  # the timed samples' recent largest latency above the offset

    def reset(self) -> None:
        counters = self.counters
        self.__init__()  # type: ignore[misc]
        self.counters = counters

    @property
    def started(self) -> bool:
        return self.offset is not None

    def timed(self, mtype: str, t: float, recv_t: float) -> str:
        """Judge a boot-clock sample: OK (use it), DROP (disagrees, held as a candidate) or
        REBOOT (confirmed: the clock is now the new boot's, the caller resets its state)."""
        self.untimed_run = 0
        off = recv_t - t
        if self.offset is None:
            self._accept(t, recv_t, off, follow=True)
            return OK
        if t < self.last_boot - REBOOT_BACK_S:
            if _confirmed(self._back, _Candidate(mtype, t, off)):
                cands = self._back
                self.reset()
                for c in cands:
                    self._accept(c.t, c.off + c.t, c.off, follow=True)
                return REBOOT
            self.counters.suspect += 1
            return DROP
        elapsed = recv_t - self.last_boot_recv
        if t > self.last_boot + max(elapsed, 0.0) + OFFSET_TOLERANCE_S + REBOOT_BACK_S:
            if _confirmed(self._ahead, _Candidate(mtype, t, off)):
                self.counters.forward_jumps += 1
                self._rebase(self._ahead, t, recv_t)
                return OK
            self.counters.suspect += 1
            return DROP
        self._back.clear()
        self._ahead.clear()
        if abs(off - self.offset) > OFFSET_TOLERANCE_S:
            # the boot clock goes on but the receive clock disagrees by more than latency jitter:
            # a step of the receive (record) clock, or one record hours off. The sample is good;
            # the offset changes only when enough samples agree on the new one.
            if _confirmed(self._step, _Candidate(mtype, t, off)):
                self.counters.steps += 1
                self._rebase(self._step, t, recv_t)
            else:
                self.last_boot = max(self.last_boot, t)
            return OK
        self._step.clear()
        self._accept(t, recv_t, off, follow=True)
        return OK

    def untimed(self, recv_t: float, mtype: str = "") -> float | None:
        """Boot-clock time of a message without one; None when the receive clock disagrees.
        Per message type (``mtype``, ``Cadence``) the times never go back (the window below moves
        with the timed messages, so a late frame could be stamped a hair before the one of its
        type that came before it, and a pipeline reads time going back as a restart), and with
        receive jitter they keep the sender's cadence instead of the receiver's."""
        t = self._untimed_time(recv_t)
        if t is None or not mtype or self.offset is None:  # (no offset yet: receive time)
            return t
        c = self._cadence.get(mtype)
        if c is None:
            self._cadence[mtype] = Cadence(t, t)
            return t
        return c.place(t, self.jitter)

    def _untimed_time(self, recv_t: float) -> float | None:
        if self.offset is None:
            return recv_t
        t = recv_t - self.offset
        self.untimed_run += 1
        if self.untimed_run > UNTIMED_ALONE:
            return t  # no timed message for a while: the untimed ones are the clock
        lead = max(UNTIMED_LEAD_S, 2.0 * self.timed_interval)
        if self.last_boot - REBOOT_BACK_S <= t <= self.last_boot + lead:
            # Arriving in a burst (a radio catching up, a busy sender or receiver) the frames carry
            # their boot times but share one receive time: an untimed one was sent between the
            # timed ones around it, so it is never stamped later than the next timed sample is due.
            return min(t, self.last_boot + self.timed_gap + UNTIMED_SLACK_S) if self.timed_gap > 0 else t
        self.counters.suspect += 1
        return None

    def now(self, recv_t: float) -> float | None:
        """Boot-clock time of a receive time (silent-link housekeeping)."""
        return None if self.offset is None else recv_t - self.offset

    # ------------------------------------------------------------------
    def _accept(self, t: float, recv_t: float, off: float, follow: bool) -> None:
        if self.offset is None or off < self.offset:
            self.offset = off  # latency can only add: the smallest offset is the truest
        elif follow:
            self.offset += 0.002 * (off - self.offset)
        self.jitter = max(off - self.offset, JITTER_DECAY * self.jitter)
        if t >= self.last_boot:
            if self.last_boot > -math.inf:
                step = t - self.last_boot
                self.timed_interval += 0.05 * (step - self.timed_interval)
                self.timed_gap = max(step, GAP_DECAY * self.timed_gap)
            self.last_boot = t
            self.last_boot_recv = recv_t

    def _rebase(self, cands: list[_Candidate], t: float, recv_t: float) -> None:
        self.offset = min(c.off for c in cands)
        self.last_boot = max(self.last_boot, t) if cands is self._step else t
        self.last_boot_recv = recv_t
        self._back.clear()
        self._ahead.clear()
        self._step.clear()


def _confirmed(cands: list[_Candidate], c: _Candidate) -> bool:
    """Add ``c`` to the candidates; True when enough agree with each other (same offset within
    the tolerance, from enough message types). Candidates disagreeing with the newest go."""
    cands[:] = [x for x in cands if abs(x.off - c.off) <= OFFSET_TOLERANCE_S]
    cands.append(c)
    types = {x.mtype for x in cands}
    n = len(cands)
    return (n >= CONFIRM_SAMPLES and len(types) >= CONFIRM_TYPES) or n >= CONFIRM_SAMPLES_ONE_TYPE
