"""Encoding one ``.852`` shot around a reply frame (the writer's half of the layout).

:func:`encode_shot` builds a shot in the layout of :mod:`nimscore.io.layout852`,
whose offsets it uses; the table of what each byte holds is in the docstring of
:mod:`nimscore.io.writer852`. :func:`record_settings` gives the ``settings`` that
write a record's file-header fields back.

Examples
--------
>>> import datetime as dt
>>> frame = bytes.fromhex("49 4D 58 10 42 25 0B 1E 56 01 7C 01") + bytes(252) + b"\\xfc"
>>> shot = encode_shot(frame, timestamp=dt.datetime(2011, 2, 2, 14, 42, 59, 820000))
>>> len(shot), shot[8:20], shot[20:33]
(384, b'02-Feb-2011\\x00', b'14:42:59\\x00.82\\x00')
"""

from __future__ import annotations

import datetime as dt
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError, InputTypeError
from .layout852 import (
    CLOCKWISE,
    DATE,
    FLAGS,
    FREQUENCY,
    GAIN,
    HEAD_ID,
    HUNDREDTHS,
    MONTHS,
    PREFIX_LENGTH,
    PROFILE_MODE,
    PULSE,
    REPLY_OFFSET,
    SECTOR,
    SHOTS,
    STEP_FAST,
    TIME,
    TRAIN,
    TRAIN_ZERO,
    TRANSDUCER_UP,
    USER_TEXT,
    VELOCITY,
    Record852,
    decode_reply_header,
    shot_prefix,
)

__all__ = ["SETTINGS_KEYS", "encode_shot", "record_settings"]

_MONTH_NAMES = tuple(name.title() for name in MONTHS)  # Win852 wrote FEB, readers take both
_FREQUENCY_CODES = {675: 0, 850: 1}  # byte 87
_USER_TEXT_MAX = USER_TEXT.stop - USER_TEXT.start - 1  # NUL-terminated

#: The keys a ``settings`` mapping may hold (all optional; ``None`` means the default).
SETTINGS_KEYS = (
    "start_gain_db",
    "sector_width_deg",
    "train_angle_deg",
    "pulse_length_us",
    "profile_mode",
    "sound_velocity_m_s",
    "user_text",
    "frequency_khz",
    "step_fast",
    "transducer_up",
    "clockwise",
)


# --- one shot ---------------------------------------------------------------------------


def _integer(settings: Mapping[str, Any], key: str, lo: int, hi: int) -> int:
    value = settings.get(key)
    if value is None:
        return 0
    return validate.integer(f"settings[{key!r}]", value, lo=lo, hi=hi)


def _multiple_of_3(settings: Mapping[str, Any], key: str, lo: int, hi: int) -> int:
    value = _integer(settings, key, lo, hi)
    if value % 3:
        raise InputError(f"settings[{key!r}]", f"must be a multiple of 3 degrees, got {value}")
    return value


def _flag(settings: Mapping[str, Any], key: str) -> bool:
    value = settings.get(key)
    return False if value is None else validate.flag(f"settings[{key!r}]", value)


def _sound_velocity_bytes(settings: Mapping[str, Any]) -> bytes:
    value = settings.get("sound_velocity_m_s")
    if value is None:
        return b"\0\0"
    tenths = validate.real("settings['sound_velocity_m_s']", value) * 10
    if not 0 < tenths <= 0x7FFF or round(tenths) == 0:  # False for NaN too
        raise InputError(
            "settings['sound_velocity_m_s']", f"must be in 0.1..3276.7 m/s, got {value!r}"
        )
    return (0x8000 | round(tenths)).to_bytes(2, "big")


def _user_text_bytes(settings: Mapping[str, Any]) -> bytes:
    value = settings.get("user_text")
    if value is None:
        return b""
    if not isinstance(value, str):
        raise InputTypeError("settings['user_text']", f"expected str, got {type(value).__name__}")
    try:
        raw = value.encode("latin-1")
    except UnicodeEncodeError as exc:
        raise InputError("settings['user_text']", f"not Latin-1 text: {exc.reason}") from exc
    if b"\0" in raw or len(raw) > _USER_TEXT_MAX:
        raise InputError(
            "settings['user_text']",
            f"must be at most {_USER_TEXT_MAX} characters without NUL, got {value!r}",
        )
    return raw


def _frequency_code(value: object) -> int:
    """Byte 87 for ``frequency_khz`` (``None`` = 675 kHz)."""
    if value is None:
        return 0
    if (
        isinstance(value, (bool, np.bool_))
        or not isinstance(value, numbers.Real)
        or float(value) not in _FREQUENCY_CODES
    ):
        raise InputError("settings['frequency_khz']", f"must be 675 or 850, got {value!r}")
    return _FREQUENCY_CODES[int(float(value))]


def _wall_clock(timestamp: object) -> dt.datetime:
    """The naive local date and time to write (``None`` = now)."""
    if timestamp is None:
        return dt.datetime.now()
    if isinstance(timestamp, np.datetime64):
        value = timestamp.astype("datetime64[us]").item()
        if not isinstance(value, dt.datetime):
            raise InputError("timestamp", f"{timestamp!r} is not a date and time")
        return value
    if not isinstance(timestamp, dt.datetime):
        raise InputTypeError(
            "timestamp", f"expected datetime.datetime, got {type(timestamp).__name__}"
        )
    if timestamp.utcoffset() is not None:
        return timestamp.astimezone().replace(tzinfo=None)
    return timestamp


def encode_shot(
    reply_frame: bytes | bytearray | memoryview,
    *,
    timestamp: dt.datetime | np.datetime64 | None = None,
    settings: Mapping[str, Any] | None = None,
) -> bytes:
    """Build one ``.852`` shot (128, 384 or 640 bytes) around a reply frame.

    Parameters
    ----------
    reply_frame : bytes-like
        The whole reply as received from the head (13, 265 or 513 bytes ending in
        ``0xFC``); it is checked with :func:`~nimscore.io.decode_reply_header` and stored
        unchanged from byte 100.
    timestamp : datetime.datetime or numpy.datetime64, optional
        When the shot was taken; ``None`` means now. The file holds naive local time
        to 1/100 s: naive values are written as they are, aware ones are converted to
        the system's local time first, and microseconds are truncated to hundredths.
    settings : mapping, optional
        Any of :data:`SETTINGS_KEYS` (table in the module docstring); a missing key or
        ``None`` gives 0 / ``False`` / 675 kHz / 0 degrees train / no sound velocity.
        ``start_gain_db`` and ``pulse_length_us`` are 0..255, ``profile_mode`` 0..4,
        ``sector_width_deg`` a multiple of 3 in 0..360, ``train_angle_deg`` a multiple
        of 3 in -210..210, ``frequency_khz`` 675 or 850.

    Returns
    -------
    bytes
        The shot.

    Raises
    ------
    FormatError
        If the reply frame is not a valid 852 reply.
    InputTypeError, InputError
        If the frame is not bytes-like, `timestamp` is not a datetime, or a setting
        has the wrong type, an unknown key or a value out of range.
    """
    header = decode_reply_header(reply_frame)
    frame = bytes(reply_frame)
    if settings is None:
        settings = {}
    elif not isinstance(settings, Mapping):
        raise InputTypeError("settings", f"expected a mapping, got {type(settings).__name__}")
    unknown = sorted(set(settings) - set(SETTINGS_KEYS), key=str)
    if unknown:
        raise InputError("settings", f"unknown keys {unknown}; known: {', '.join(SETTINGS_KEYS)}")
    when = _wall_clock(timestamp)
    frequency_code = _frequency_code(settings.get("frequency_khz"))
    flags = (
        _flag(settings, "step_fast") * STEP_FAST
        | _flag(settings, "transducer_up") * TRANSDUCER_UP
        | _flag(settings, "clockwise") * CLOCKWISE
    )
    text = _user_text_bytes(settings)

    size, _ = SHOTS[header.kind]
    shot = bytearray(size)
    shot[:PREFIX_LENGTH] = shot_prefix(size)
    shot[DATE] = f"{when.day:02d}-{_MONTH_NAMES[when.month - 1]}-{when.year:04d}\0".encode()
    shot[TIME] = f"{when.hour:02d}:{when.minute:02d}:{when.second:02d}\0".encode()
    shot[HUNDREDTHS] = f".{when.microsecond // 10_000:02d}\0".encode()
    shot[FLAGS] = flags
    shot[GAIN] = _integer(settings, "start_gain_db", 0, 255)
    shot[SECTOR] = _multiple_of_3(settings, "sector_width_deg", 0, 360) // 3
    shot[TRAIN] = _multiple_of_3(settings, "train_angle_deg", -210, 210) // 3 + TRAIN_ZERO
    shot[42], shot[43] = 20, 9  # "always 20", "always 9"
    shot[PULSE] = _integer(settings, "pulse_length_us", 0, 255)
    shot[PROFILE_MODE] = _integer(settings, "profile_mode", 0, 4)
    shot[VELOCITY : VELOCITY + 2] = _sound_velocity_bytes(settings)
    shot[USER_TEXT.start : USER_TEXT.start + len(text)] = text
    shot[FREQUENCY] = frequency_code
    shot[HEAD_ID] = header.head_id
    shot[REPLY_OFFSET : REPLY_OFFSET + len(frame)] = frame
    return bytes(shot)


def record_settings(record: Record852) -> dict[str, Any]:
    """The ``settings`` mapping that writes `record`'s file-header fields back.

    Examples
    --------
    >>> import numpy as np
    >>> from nimscore.devices.sonar852 import encode_reply
    >>> from nimscore.io.layout852 import parse_shot
    >>> shot = encode_shot(encode_reply(np.zeros(500, np.uint8)), settings={"user_text": "pool"})
    >>> settings = record_settings(parse_shot(shot))
    >>> settings["user_text"], settings["sound_velocity_m_s"], settings["frequency_khz"]
    ('pool', None, 675)
    """
    if not isinstance(record, Record852):
        raise InputTypeError("record", f"expected Record852, got {type(record).__name__}")
    return {
        "start_gain_db": record.start_gain_db,
        "sector_width_deg": record.sector_width_deg,
        "train_angle_deg": record.train_angle_deg,
        "pulse_length_us": record.pulse_length_us,
        "profile_mode": record.profile_mode,
        "sound_velocity_m_s": record.sound_velocity_m_s if record.sound_velocity_set else None,
        "user_text": record.user_text,
        "frequency_khz": record.frequency_khz,
        "step_fast": record.step_fast,
        "transducer_up": record.transducer_up,
        "clockwise": record.clockwise_flag,
    }
