"""Roving Networks BlueSentry Bluetooth 8-channel 16-bit A/D module: protocol and driver."""

from __future__ import annotations

from . import protocol
from .driver import BlueSentry, BlueSentryStats, Samples, is_bluetooth_address
from .protocol import AdcFrameParser, Sample, encode_frame, init_string

__all__ = [
    "AdcFrameParser",
    "BlueSentry",
    "BlueSentryStats",
    "Sample",
    "Samples",
    "encode_frame",
    "init_string",
    "is_bluetooth_address",
    "protocol",
]
