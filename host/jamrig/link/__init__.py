"""Byte link to a device: reliable commands, telemetry and events over any pyserial URL."""

from jamrig.link.errors import HandshakeError, LinkError, LinkTimeout, NakError
from jamrig.link.link import Link, LinkTiming
from jamrig.link.stats import LinkStats

__all__ = ["HandshakeError", "Link", "LinkError", "LinkStats", "LinkTimeout", "LinkTiming", "NakError"]
