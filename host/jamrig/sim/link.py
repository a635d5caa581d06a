"""The simulated device's link: frames in (the shared codec), duplicate detection, replies and events out, the UART.

The device side of SPEC.md and DEVICE.md's "Replies and duplicates": every frame that passes COBS and CRC is a
command, answered once (a retransmission gets the stored reply again, not a second execution; a HEARTBEAT is not
answered and leaves the stored reply alone); frames that fail are counted in frames_bad. What the device sends
waits in `tx` and leaves at the baud rate into `wire`.
"""

from __future__ import annotations

from collections.abc import Callable

from jamrig.protocol import messages as m
from jamrig.protocol.frame import FrameError, FrameSplitter, RawFrame, encode_frame

Execute = Callable[[m.Message], m.Message | None]  # None: not answered (HEARTBEAT)


class SimLink:
    """Bytes in (`feed`), commands executed through `execute`, bytes out (`tx` then `wire`, `uart_tick`)."""

    def __init__(self, baud: int, tick_s: float, on_command: Callable[[], None]) -> None:
        self.split = FrameSplitter(m.MAX_COMMAND_WIRE - 1)  # a device receives commands only, as the firmware
        self.on_command = on_command  # every decoded command restarts the watchdog
        self.tx = bytearray()
        self.wire = bytearray()
        self.bytes_per_tick = baud / 10.0 * tick_s
        self.credit = 0.0
        self.frames_bad = 0
        self.commands_executed = 0
        self.event_seq = 0
        self.stream_seq = 0
        self._last_key: tuple[int, int, bytes] | None = None
        self._last_reply = b""
        self.after_reply: list[Callable[[], None]] = []  # run once the reply is queued (e.g. ABORT's events)

    def feed(self, data: bytes, execute: Execute) -> None:
        """Host-to-device bytes: each complete frame is answered."""
        for item in self.split.feed(data):
            if isinstance(item, FrameError):
                if item.kind != "empty":
                    self.frames_bad += 1
                continue
            self._on_frame(item, execute)

    def _on_frame(self, raw: RawFrame, execute: Execute) -> None:
        cls = m.MESSAGES.get(raw.msg_id)
        if raw.version != m.PROTOCOL_VERSION or cls is None:
            self.frames_bad += 1
            return
        self.on_command()
        key = (raw.seq, raw.msg_id, raw.crc)
        if key == self._last_key:
            self.tx += self._last_reply
            return
        if cls.DIRECTION != "host_to_device":
            self.reply(m.Nak(command_id=raw.msg_id, error=m.NakCode.UNKNOWN_COMMAND), raw.seq)
            return
        try:
            msg = cls.unpack_payload(raw.payload)
        except m.LengthError:
            if cls is not m.Hello:
                self.reply(m.Nak(command_id=raw.msg_id, error=m.NakCode.BAD_LENGTH), raw.seq)
                return
            # HELLO is answered whatever its length; one without a 4-byte hash matches no schema
            msg = m.Hello(schema_hash=m.SCHEMA_HASH ^ 0xFFFFFFFF)
        self.commands_executed += 1  # before executing: a STATUS counts itself, as on the firmware
        answer = execute(msg)
        if answer is None:  # HEARTBEAT: not an execution
            self.commands_executed -= 1
            return
        frame = self.reply(answer, raw.seq)
        if isinstance(answer, m.Nak):
            self.commands_executed -= 1
        else:
            self._last_key = key
            self._last_reply = frame
        for action in self.after_reply:
            action()
        self.after_reply.clear()

    def reply(self, message: m.Message, seq: int) -> bytes:
        """Queue a reply carrying the command's sequence number; returns its frame."""
        frame = encode_frame(message, seq)
        self.tx += frame
        return frame

    def event(self, message: m.Message) -> None:
        """Queue an event with the device's running event number."""
        self.tx += encode_frame(message, self.event_seq)
        self.event_seq = (self.event_seq + 1) & 0xFF

    def stream(self, message: m.Message) -> None:
        """Queue a stream frame (SAMPLES) with its own running number."""
        self.tx += encode_frame(message, self.stream_seq)
        self.stream_seq = (self.stream_seq + 1) & 0xFF

    def uart_tick(self) -> None:
        """One control tick of the UART: baud/10 bytes per second move from tx to the wire."""
        if not self.tx:
            self.credit = 0.0
            return
        self.credit += self.bytes_per_tick
        n = int(self.credit)
        if n:
            n = min(n, len(self.tx))
            self.wire += self.tx[:n]
            del self.tx[:n]
            self.credit -= n
