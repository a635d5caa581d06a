"""Link: frames over a pyserial port with a reader thread, reliable commands and loss counting."""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import serial

from jamrig.link.errors import LinkError, LinkTimeout, NakError
from jamrig.link.stats import LinkStats
from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.protocol.frame import Frame, FrameError, FrameReassembler, encode_frame


class SerialLike(Protocol):
    """What the link needs of a port (pyserial's Serial, or a fault-injecting wrapper)."""

    def read(self, size: int = 1) -> bytes: ...
    def write(self, data: bytes) -> int | None: ...
    def close(self) -> None: ...

    @property
    def in_waiting(self) -> int: ...


class Received(NamedTuple):
    """A device-initiated frame (stream or event) with its host arrival time (a named tuple: one per frame)."""

    frame: Frame
    host_t_s: float


class RetransmitTimer:
    """Adaptive retransmission timeout (SPEC.md §8, after RFC 6298; Karn's rule)."""

    def __init__(self, initial_s: float = 0.25, min_s: float = 0.03, max_s: float = 2.0) -> None:
        self.min_s, self.max_s = min_s, max_s
        self.rto_s = initial_s
        self.srtt_s: float | None = None
        self.rttvar_s = 0.0

    def sample(self, rtt_s: float) -> None:
        if self.srtt_s is None:
            self.srtt_s, self.rttvar_s = rtt_s, rtt_s / 2
        else:
            self.rttvar_s = 0.75 * self.rttvar_s + 0.25 * abs(self.srtt_s - rtt_s)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt_s
        self.rto_s = min(self.max_s, max(self.min_s, self.srtt_s + max(0.01, 4 * self.rttvar_s)))

    def backoff(self) -> None:
        self.rto_s = min(self.max_s, self.rto_s * 2)


@dataclass(frozen=True, slots=True)
class LinkTiming:
    """The host's timings, all derived from the device's heartbeat watchdog (SPEC.md section 8, Keepalive).

    keepalive_s: a HEARTBEAT this often, from the shortest watchdog any device may be configured with, so
        four lost in a row still keep it alive; rto_max_s: the retransmission timeout's ceiling; budget_s:
        a command is retried until it has been tried for this long (and at least `retries` + 1 times).
    """

    watchdog_s: float
    keepalive_s: float
    rto_max_s: float
    budget_s: float

    @classmethod
    def for_watchdog(cls, watchdog_s: float) -> LinkTiming:
        shortest_s = m.DeviceConfig.LIMITS["heartbeat_timeout_ms"][0] / 1000.0
        if watchdog_s < shortest_s:
            raise ValueError(f"heartbeat timeout {watchdog_s:g} s: the device allows at least {shortest_s:g} s")
        return cls(watchdog_s, keepalive_s=shortest_s / 5, rto_max_s=min(2.0, watchdog_s / 4), budget_s=watchdog_s)

    def check(self) -> None:
        """The consistency SPEC.md asks for; raises ValueError naming what is off."""
        problems = []
        if self.keepalive_s * 5 > self.watchdog_s + 1e-9:
            problems.append(f"keepalive every {self.keepalive_s:g} s leaves fewer than 5 tries in the watchdog")
        if self.rto_max_s * 4 > self.watchdog_s + 1e-9:
            problems.append(f"a {self.rto_max_s:g} s retransmission timeout leaves fewer than 4 tries in the watchdog")
        if self.budget_s < self.watchdog_s:
            problems.append(f"commands give up after {self.budget_s:g} s, before the watchdog's {self.watchdog_s:g} s")
        if problems:
            raise ValueError("link timings inconsistent with the watchdog: " + "; ".join(problems))


# While bytes stream in (the last came less than READ_STREAMING_GAP_S ago), the reader waits READ_COALESCE_S after a
# short read for more (a full 1 Mbaud line brings 500 B in that time; a USB serial adapter delivers in 1 ms packets
# anyway) and takes them in one read: a streaming line costs some two hundred reads a second instead of one per
# handful of bytes. While a command waits for its reply (a command sent ends the wait at once), and after a quiet
# line, bytes are taken as they come.
READ_COALESCE_S = 0.005
READ_STREAMING_GAP_S = 0.01
READ_BATCH_BYTES = 1024  # a read of at least this much was a backlog: read again at once

DEFAULT_TIMING = LinkTiming.for_watchdog(contract.DEFAULT_CONFIG.heartbeat_timeout_ms / 1000.0)


class Link:
    """One connection to a device.

    `request()` sends a command and waits for its reply (ACK, NAK or a data reply), retransmitting
    the identical frame after an adaptive timeout until it has been tried `retries` + 1 times and for
    the timing's budget; the device recognises the repeated sequence number and does not execute it
    twice. `keepalive()` sends a HEARTBEAT on a path of its own (no reply awaited, no command lock),
    so a retrying command never delays it. Device-initiated frames (SAMPLES and events) go to
    `received` (a queue) or to `on_receive`. Sample-counter and event-sequence gaps are counted in `stats`.
    """

    def __init__(
        self,
        port: str | SerialLike,
        baudrate: int = 115200,
        *,
        retries: int = 8,
        on_receive: Callable[[Received], None] | None = None,
    ) -> None:
        self.port: Any = serial.serial_for_url(port, baudrate=baudrate, timeout=0.02) if isinstance(port, str) else port
        self.retries = retries
        self.stats = LinkStats()
        self.timing = DEFAULT_TIMING
        self.timer = RetransmitTimer(max_s=self.timing.rto_max_s)
        self.received: queue.Queue[Received] = queue.Queue()
        self.on_receive = on_receive
        self.last_rx_host_t_s = time.monotonic()
        self._seq = 0
        self._cmd_lock = threading.Lock()
        self._reply_cond = threading.Condition()
        self._pending: tuple[int, int] | None = None  # (seq, command id)
        self._reply: Frame | None = None
        self._next_sample: int | None = None
        self._next_event_seq: int | None = None
        self._dropped_base = 0
        self.first_sample_counter: int | None = None
        self._closed = threading.Event()
        self._command_sent = threading.Event()  # wakes the reader out of its coalescing wait
        self._error: BaseException | None = None
        self._write_lock = threading.Lock()
        self._reader = threading.Thread(target=self._read_loop, name="jamrig-link-reader", daemon=True)
        self._reader.start()

    # ------------------------------------------------------------------ public

    def set_timing(self, timing: LinkTiming) -> None:
        """Timings for the watchdog the device was configured with (checked for consistency)."""
        timing.check()
        self.timing = timing
        self.timer.max_s = timing.rto_max_s
        self.timer.rto_s = min(self.timer.rto_s, timing.rto_max_s)

    def keepalive(self) -> None:
        """One HEARTBEAT (seq 0, not answered); raises LinkError when the port failed."""
        self._check_open()
        self._write(encode_frame(m.Heartbeat(), 0))
        self.stats.add(heartbeats=1)

    def request(self, message: m.Message, *, retries: int | None = None) -> m.Message:
        """Sends a command and returns its reply; raises NakError, LinkTimeout or LinkError."""
        if message.DIRECTION != "host_to_device":
            raise ValueError(f"{message.NAME} is not a command")
        if message.REPLY == "none":
            raise ValueError(f"{message.NAME} is not answered: use keepalive()")
        retries = self.retries if retries is None else retries
        with self._cmd_lock:
            self._check_open()
            self._seq = (self._seq + 1) & 0xFF
            seq = self._seq
            wire = encode_frame(message, seq)
            with self._reply_cond:
                self._pending, self._reply = (seq, message.ID), None
            self._command_sent.set()
            self.stats.add(commands=1)
            try:
                first_s = time.monotonic()
                attempt = 0
                while attempt <= retries or time.monotonic() - first_s < self.timing.budget_s:
                    sent_s = time.monotonic()
                    self._write(wire)
                    if attempt:
                        self.stats.add(retransmits=1)
                    reply = self._wait_reply(sent_s + self.timer.rto_s)
                    if reply is not None:
                        if attempt == 0:  # Karn: only unambiguous round trips update the timer
                            rtt = time.monotonic() - sent_s
                            self.timer.sample(rtt)
                            self.stats.rtt_s = rtt
                        return self._check_reply(message, reply.message)
                    self.timer.backoff()
                    attempt += 1
                self.stats.add(timeouts=1)
                raise LinkTimeout(f"{message.NAME}: no reply after {attempt} attempts in "
                                  f"{time.monotonic() - first_s:.1f} s")
            finally:
                with self._reply_cond:
                    self._pending = None

    def close(self) -> None:
        self._closed.set()
        self._reader.join(timeout=1.0)
        with contextlib.suppress(Exception):  # a port that already failed must not hide the first error
            self.port.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def sample_span(self) -> int:
        """Samples the device numbered since the first one this link saw (received + lost)."""
        if self.first_sample_counter is None or self._next_sample is None:
            return 0
        return (self._next_sample - self.first_sample_counter) & 0xFFFFFFFF

    @property
    def reader_thread_id(self) -> int:
        """The reader thread's identifier (`threading.get_ident` form), e.g. for its CPU clock."""
        ident = self._reader.ident
        assert ident is not None  # started in __init__
        return ident

    @property
    def alive(self) -> bool:
        return not self._closed.is_set() and self._error is None

    @property
    def error(self) -> BaseException | None:
        return self._error

    # ------------------------------------------------------------------ internals

    def _check_open(self) -> None:
        if self._error is not None:
            raise LinkError(f"link lost: {self._error}") from self._error
        if self._closed.is_set():
            raise LinkError("link closed")

    def _write(self, data: bytes) -> None:
        with self._write_lock:
            try:
                self.port.write(data)
            except (OSError, serial.SerialException) as exc:
                self._error = exc
                raise LinkError(f"write failed: {exc}") from exc
        self.stats.add(bytes_out=len(data))

    def _wait_reply(self, deadline_s: float) -> Frame | None:
        with self._reply_cond:
            while self._reply is None:
                if self._error is not None:
                    self._check_open()
                remaining = deadline_s - time.monotonic()
                if remaining <= 0:
                    return None
                self._reply_cond.wait(remaining)
            return self._reply

    @staticmethod
    def _check_reply(command: m.Message, reply: m.Message) -> m.Message:
        if isinstance(reply, m.Nak):
            raise NakError(command.NAME, reply.error)
        return reply

    def _read_loop(self) -> None:
        reassembler = FrameReassembler()
        while not self._closed.is_set():
            try:
                chunk = self.port.read(max(1, getattr(self.port, "in_waiting", 0) or 1))
                streaming = time.monotonic() - self.last_rx_host_t_s < READ_STREAMING_GAP_S
                waiting = self._pending is not None  # a command waits for its reply: take bytes as they come
                if chunk and streaming and not waiting and len(chunk) < READ_BATCH_BYTES:  # let the stream fill in
                    self._command_sent.wait(READ_COALESCE_S)
                    self._command_sent.clear()
                    more = getattr(self.port, "in_waiting", 0)
                    if more:
                        chunk += self.port.read(more)
            except (OSError, serial.SerialException, TypeError, AttributeError) as exc:
                if not self._closed.is_set():
                    self._error = exc
                    with self._reply_cond:
                        self._reply_cond.notify_all()
                return
            if not chunk:
                continue
            now = time.monotonic()
            self.last_rx_host_t_s = now
            frames: list[Frame] = []
            for item in reassembler.feed(chunk):
                if isinstance(item, FrameError):
                    if item.kind == "bad_crc":
                        self.stats.add(crc_errors=1)
                    elif item.kind == "wrong_version":
                        self.stats.add(version_errors=1)
                    elif item.kind != "empty":
                        self.stats.add(framing_errors=1)
                    continue
                frames.append(item)
            # the chunk's counts in one update, before any of its frames is handed on
            samples = sum(len(f.message.samples) for f in frames if isinstance(f.message, m.Samples))
            self.stats.add(bytes_in=len(chunk), frames_ok=len(frames), samples=samples)
            for frame in frames:
                self._dispatch(frame, now)

    def _dispatch(self, frame: Frame, now: float) -> None:
        msg = frame.message
        if msg.KIND == "reply":
            with self._reply_cond:
                pending = self._pending
                command_id = getattr(msg, "command_id", None)
                matches = pending is not None and frame.seq == pending[0] and self._reply is None
                if matches and command_id is not None and command_id != pending[1]:
                    matches = False
                if matches and command_id is None and m.MESSAGES[pending[1]].REPLY != msg.NAME:
                    matches = False
                if matches:
                    self._reply = frame
                    if isinstance(msg, m.Nak):
                        self.stats.add(naks=1)
                    self._reply_cond.notify_all()
                else:
                    self.stats.add(duplicates=1)
            return
        if isinstance(msg, m.Samples):
            self._count_samples(msg)
        else:
            self._count_event(frame.seq)
        item = Received(frame, now)
        if self.on_receive is not None:
            self.on_receive(item)
        else:
            self.received.put(item)

    def _count_samples(self, msg: m.Samples) -> None:
        n = len(msg.samples)
        if self._next_sample is not None:
            gap = (msg.first_counter - self._next_sample) & 0xFFFFFFFF
            if gap and gap < 0x80000000:
                self.stats.add(samples_lost=gap)
        else:
            self._dropped_base = msg.dropped_total  # drops before this link connected
            self.first_sample_counter = msg.first_counter
        self._next_sample = (msg.first_counter + n) & 0xFFFFFFFF
        dropped = msg.dropped_total - self._dropped_base - self.stats.device_dropped
        if dropped > 0:
            self.stats.add(device_dropped=dropped)  # the samples themselves are counted with their chunk

    def _count_event(self, seq: int) -> None:
        if self._next_event_seq is not None:
            gap = (seq - self._next_event_seq) & 0xFF
            if gap and gap < 0x80:
                self.stats.add(events_lost=gap)
        self._next_event_seq = (seq + 1) & 0xFF
        self.stats.add(events=1)
