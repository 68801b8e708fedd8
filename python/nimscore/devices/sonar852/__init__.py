"""Imagenex 852 scanning sonar / echo sounder: protocol and driver."""

from __future__ import annotations

from .driver import Sonar852
from .protocol import (
    DATA_POINTS,
    FREQUENCIES_KHZ,
    RANGES_M,
    BadHeaderError,
    BadLengthError,
    BadTerminatorError,
    DataCountError,
    FrameParser,
    HeadPositionError,
    SonarReply,
    SonarSettings,
    decode_reply,
    decode_switch,
    encode_reply,
    encode_switch,
    head_angle_to_position,
    position_to_head_angle,
)

__all__ = [
    "DATA_POINTS",
    "FREQUENCIES_KHZ",
    "RANGES_M",
    "BadHeaderError",
    "BadLengthError",
    "BadTerminatorError",
    "DataCountError",
    "FrameParser",
    "HeadPositionError",
    "Sonar852",
    "SonarReply",
    "SonarSettings",
    "decode_reply",
    "decode_switch",
    "encode_reply",
    "encode_switch",
    "head_angle_to_position",
    "position_to_head_angle",
]
