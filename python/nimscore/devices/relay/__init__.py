"""NCD R8x Pro (R810 Pro) / ProXR relay boards: protocol, driver, water sampler."""

from __future__ import annotations

from .driver import PORT_ERRORS, RelayBoard, WaterSampler
from .protocol import (
    ACK,
    MODES,
    N_RELAYS,
    RelayCommand,
    decode_ack,
    decode_command,
    decode_pattern,
    decode_relay,
    decode_test,
    encode_all_off,
    encode_all_on,
    encode_invert,
    encode_off,
    encode_on,
    encode_pattern,
    encode_read,
    encode_read_all,
    encode_test,
    reply_length,
)

__all__ = [
    "ACK",
    "MODES",
    "N_RELAYS",
    "PORT_ERRORS",
    "RelayBoard",
    "RelayCommand",
    "WaterSampler",
    "decode_ack",
    "decode_command",
    "decode_pattern",
    "decode_relay",
    "decode_test",
    "encode_all_off",
    "encode_all_on",
    "encode_invert",
    "encode_off",
    "encode_on",
    "encode_pattern",
    "encode_read",
    "encode_read_all",
    "encode_test",
    "reply_length",
]
