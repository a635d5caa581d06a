"""Exceptions raised by the link layer."""

from __future__ import annotations

from jamrig.protocol import messages as m


class LinkError(RuntimeError):
    """The link to the device failed (closed, lost, unusable)."""


class LinkTimeout(LinkError):
    """A command got no reply after all retransmissions."""


class HandshakeError(LinkError):
    """The device speaks another protocol version or schema."""


class NakError(LinkError):
    """The device refused a command."""

    def __init__(self, command: str, code: int) -> None:
        try:
            name = m.NakCode(code).name.lower()
        except ValueError:
            name = f"code {code}"
        super().__init__(f"device refused {command}: {name}")
        self.command = command
        self.code = code
        self.name = name
