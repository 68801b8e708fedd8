"""NCD R8x Pro / ProXR relay board protocol: pure bytes in, objects out, no I/O.

Byte values are those of ``shared/docs/devices.md`` §3: every command is two
raw bytes, 254 (0xFE) and a command byte.

* ``254, 0..7`` relay 1..8 off, ``254, 8..15`` relay 1..8 on, ``254, 29`` all
  off, ``254, 30`` all on, ``254, 31`` invert all: reply 85 on a ProXR in
  reporting mode (the default); UNCONFIRMED for the R8x Pro;
* ``254, 16..23`` read relay 1..8: reply 0 (off) or 1 (on);
* ``254, 24`` read all relays: reply 0..255, bit 0 = relay 1;
* ``254, 33`` test two-way communication: reply 85 ('U') run mode,
  86 configuration mode, 87 lockdown mode.

Relays are numbered 1..8 here ("254, 0 for first relay"); the thesis's
``relay.py`` numbers them 0..7 (``on(number)`` sends ``254, number + 8``).

Whether an R8x Pro (the thesis's R810 Pro) acknowledges relay commands with
85 is not confirmed by any available source, so :func:`reply_length` and
:func:`decode_ack` take ``expect_ack``: with ``False`` no reply, or a lone 85,
is accepted.

Examples
--------
>>> from nimscore.devices.relay.protocol import (
...     decode_pattern, encode_off, encode_on, encode_test)
>>> list(encode_on(1)), list(encode_off(8)), list(encode_test())
([254, 8], [254, 7], [254, 33])
>>> decode_pattern(bytes([0b00000101]))
(True, False, True, False, False, False, False, False)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ...errors import InputError, InputTypeError, ProtocolError
from ...validate import flag, integer

__all__ = [
    "ACK",
    "ALL_OFF",
    "ALL_ON",
    "INVERT",
    "MODES",
    "N_RELAYS",
    "OFF_BASE",
    "ON_BASE",
    "PREFIX",
    "READ_ALL",
    "READ_BASE",
    "TEST",
    "RelayCommand",
    "check_relay",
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

#: First byte of every command.
PREFIX = 254
#: ``254, OFF_BASE + n - 1`` switches relay n off.
OFF_BASE = 0
#: ``254, ON_BASE + n - 1`` switches relay n on.
ON_BASE = 8
#: ``254, READ_BASE + n - 1`` reads relay n (reply 0 or 1).
READ_BASE = 16
#: Read all relays (reply: bit pattern, bit 0 = relay 1).
READ_ALL = 24
#: All relays off / on, invert all.
ALL_OFF = 29
ALL_ON = 30
INVERT = 31
#: Test two-way communication (reply: the board's mode).
TEST = 33
#: The acknowledgement byte ('U').
ACK = 85
#: Replies to :data:`TEST` and the board mode each means.
MODES = {85: "run", 86: "configuration", 87: "lockdown"}
#: Relays on one R8x Pro board (one ProXR bank).
N_RELAYS = 8

#: Command kinds by what their reply is.
_ACKED = ("off", "on", "all_off", "all_on", "invert")


@dataclass(frozen=True)
class RelayCommand:
    """One decoded command.

    Attributes
    ----------
    op : str
        ``"off"``, ``"on"``, ``"read"``, ``"read_all"``, ``"all_off"``,
        ``"all_on"``, ``"invert"`` or ``"test"``.
    relay : int or None
        1..8 for ``off`` / ``on`` / ``read``, otherwise None.
    """

    op: str
    relay: int | None = None

    @property
    def acked(self) -> bool:
        """Whether a board in reporting mode answers this command with 85."""
        return self.op in _ACKED


def check_relay(relay: Any, argument: str = "relay") -> int:
    """Validate a relay number (1..8) and return it as an ``int``.

    Raises
    ------
    InputTypeError
        ``relay`` is not an integer (``bool`` is refused).
    InputError
        ``relay`` is outside 1..8.
    """
    return integer(argument, relay, lo=1, hi=N_RELAYS)


def _bytes(data: object, argument: str = "data") -> bytes:
    """``data`` as ``bytes``; only bytes, bytearray and memoryview are bytes here."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise InputTypeError(argument, f"expected bytes, got {type(data).__name__}")
    return bytes(data)


def _cmd(byte: int) -> bytes:
    return bytes((PREFIX, byte))


def encode_off(relay: int) -> bytes:
    """``254, relay - 1``: switch relay 1..8 off."""
    return _cmd(OFF_BASE + check_relay(relay) - 1)


def encode_on(relay: int) -> bytes:
    """``254, relay + 7``: switch relay 1..8 on."""
    return _cmd(ON_BASE + check_relay(relay) - 1)


def encode_read(relay: int) -> bytes:
    """``254, relay + 15``: read relay 1..8 (reply 0 or 1)."""
    return _cmd(READ_BASE + check_relay(relay) - 1)


def encode_read_all() -> bytes:
    """``254, 24``: read all relays (reply: bit pattern)."""
    return _cmd(READ_ALL)


def encode_all_off() -> bytes:
    """``254, 29``: all relays off."""
    return _cmd(ALL_OFF)


def encode_all_on() -> bytes:
    """``254, 30``: all relays on."""
    return _cmd(ALL_ON)


def encode_invert() -> bytes:
    """``254, 31``: invert all relays (the thesis's ``toggle_all``)."""
    return _cmd(INVERT)


def encode_test() -> bytes:
    """``254, 33``: test two-way communication (reply 85 / 86 / 87)."""
    return _cmd(TEST)


def decode_command(data: bytes) -> RelayCommand:
    """Decode one two-byte command (the board's side, used by the simulator).

    Raises
    ------
    ProtocolError
        Not two bytes, no 254 prefix, or a command byte outside this set.
    """
    data = _bytes(data)
    if len(data) != 2:
        raise ProtocolError(f"a relay command is 2 bytes, got {len(data)}: {data.hex()}")
    if data[0] != PREFIX:
        raise ProtocolError(f"a relay command starts with 254, got {data[0]}")
    c = data[1]
    if OFF_BASE <= c < OFF_BASE + N_RELAYS:
        return RelayCommand("off", c - OFF_BASE + 1)
    if ON_BASE <= c < ON_BASE + N_RELAYS:
        return RelayCommand("on", c - ON_BASE + 1)
    if READ_BASE <= c < READ_BASE + N_RELAYS:
        return RelayCommand("read", c - READ_BASE + 1)
    simple = {READ_ALL: "read_all", ALL_OFF: "all_off", ALL_ON: "all_on", INVERT: "invert"}
    if c in simple:
        return RelayCommand(simple[c])
    if c == TEST:
        return RelayCommand("test")
    raise ProtocolError(f"unsupported relay command byte {c}")


def reply_length(command: bytes, *, expect_ack: bool = True) -> int:
    """Bytes the board answers ``command`` with: 1, or 0 for an unacknowledged command.

    Reads and the test always answer one byte; relay commands answer one
    acknowledgement byte only if ``expect_ack``.
    """
    expect_ack = flag("expect_ack", expect_ack)
    return 1 if (expect_ack or not decode_command(_bytes(command, "command")).acked) else 0


def _one(data: bytes, what: str) -> int:
    data = _bytes(data)
    if len(data) != 1:
        raise ProtocolError(f"{what}: expected 1 byte, got {len(data)}: {bytes(data).hex()}")
    return data[0]


def decode_ack(data: bytes, *, expect_ack: bool = True) -> None:
    """Check the reply to a relay command.

    Parameters
    ----------
    data : bytes
        What the board sent.
    expect_ack : bool
        True: exactly ``b"U"`` (85). False: nothing, or a lone 85.

    Raises
    ------
    ProtocolError
        Anything else.
    """
    expect_ack = flag("expect_ack", expect_ack)
    if not expect_ack and not _bytes(data):
        return
    b = _one(data, "acknowledgement")
    if b != ACK:
        raise ProtocolError(f"expected the acknowledgement 85, got {b}")


def decode_relay(data: bytes) -> bool:
    """The reply to a read of one relay: ``b"\\x00"`` off, ``b"\\x01"`` on.

    Raises
    ------
    ProtocolError
        Not exactly one byte 0 or 1.
    """
    b = _one(data, "relay status")
    if b not in (0, 1):
        raise ProtocolError(f"relay status must be 0 or 1, got {b}")
    return b == 1


def decode_pattern(data: bytes) -> tuple[bool, ...]:
    """The reply to read-all: 8 states, index 0 = relay 1 (bit 0).

    Raises
    ------
    ProtocolError
        Not exactly one byte.
    """
    b = _one(data, "relay pattern")
    return tuple(bool(b >> i & 1) for i in range(N_RELAYS))


def encode_pattern(states: Any) -> bytes:
    """The read-all reply for 8 states (inverse of :func:`decode_pattern`)."""
    try:
        s = tuple(states)
    except TypeError:
        raise InputTypeError("states", f"expected 8 states, got {type(states).__name__}") from None
    if len(s) != N_RELAYS:
        raise InputError("states", f"must have {N_RELAYS} entries, got {len(s)}")
    return bytes((sum(1 << i for i, on in enumerate(s) if on),))


def decode_test(data: bytes) -> int:
    """The reply to the test command: 85 run, 86 configuration, 87 lockdown.

    Raises
    ------
    ProtocolError
        Not exactly one of those bytes.
    """
    b = _one(data, "test reply")
    if b not in MODES:
        raise ProtocolError(f"test reply must be 85, 86 or 87, got {b}")
    return b
