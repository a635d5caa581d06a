"""The jamrig wire protocol: generated messages plus the frame codec."""

from jamrig.protocol import messages
from jamrig.protocol.frame import Frame, FrameError, FrameReassembler, decode_frame, encode_frame

__all__ = ["Frame", "FrameError", "FrameReassembler", "decode_frame", "encode_frame", "messages"]
