"""Roving Networks BlueSentry ASCII protocol: pure bytes in, objects out, no I/O.

Commands are single characters (``shared/docs/devices.md`` §2.2); the sample
rate is ``18000 / D`` with ``D`` sent as ``d`` + 4 hex digits (§2.3); a Full
ASCII frame is ``-SSSS 1111 2222 3333 4444 \\n\\r`` with a hex sequence number
and one 16-bit hex value per channel, 0x0000 = 0 V and 0xFFFF = 5 V (§2.4).

Examples
--------
>>> from nimscore.devices.bluesentry import protocol as bs
>>> bs.init_string(1.0)
b'!p3ad4650\\n'
>>> bs.rate(200)
b'd005A'
>>> p = bs.AdcFrameParser()
>>> [s.sequence for s in p.feed(b"?-0001 FFFF 0000 \\n\\r-00")]
[1]
>>> s = p.feed(b"02 8000 0001 \\n\\r")[0]
>>> s.sequence, s.values, round(s.volts[0], 4)
(2, (32768, 1), 2.5)
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ...errors import InputError, InputTypeError
from ...validate import integer, positive

__all__ = [
    "CLOCK_HZ",
    "FULL_SCALE",
    "MAX_CHANNELS",
    "VREF",
    "AdcFrameParser",
    "Sample",
    "ascii_mode",
    "channels",
    "comma",
    "delay_for_rate",
    "encode_frame",
    "init_string",
    "power",
    "rate",
    "rate_for_delay",
    "raw_to_volts",
    "single",
    "stop",
    "toggle_stream",
    "volts_to_raw",
]

#: The rate is ``CLOCK_HZ / D`` (BS-UM p.9).
CLOCK_HZ = 18000
#: Raw value of +5 V.
FULL_SCALE = 0xFFFF
#: A/D range, volts.
VREF = 5.0
MAX_CHANNELS = 8
#: Longest line the parser holds while waiting for its end (a frame of 8 channels is 46 bytes).
MAX_LINE = 128
SEQUENCE_MODULO = 0x10000

_FRAME = re.compile(rb"-([0-9A-Fa-f]{4})((?:[ ,]+[0-9A-Fa-f]{4}){1,8})")
_VALUE = re.compile(rb"[0-9A-Fa-f]{4}")
_EOL = re.compile(rb"[\r\n]")
_LEAD = b"? \t"  # idle prompts and blanks before a frame
_TRAIL = b"? \t,"


# -- commands ------------------------------------------------------------------------
def stop() -> bytes:
    """``!``: stop continuous A/D output."""
    return b"!"


def toggle_stream() -> bytes:
    """``$``: toggle continuous A/D output (the thesis's "start")."""
    return b"$"


def single() -> bytes:
    """``*``: one acquisition of every enabled channel."""
    return b"*"


def ascii_mode() -> bytes:
    """``a``: ASCII output."""
    return b"a"


def comma() -> bytes:
    """``,``: comma-delimited output in ASCII mode (the default is spaces)."""
    return b","


def channels(n: int) -> bytes:
    """``1``..``8``: number of channels sampled.

    Raises
    ------
    InputError
        ``n`` is not in 1..8.
    """
    return str(integer("n", n, lo=1, hi=MAX_CHANNELS)).encode()


def power(mask: int) -> bytes:
    """``p`` + digit: power outputs, Power1 = bit 0, Power2 = bit 1 (``p3``: both on)."""
    return b"p" + str(integer("mask", mask, lo=0, hi=3)).encode()


def delay_for_rate(hz: float) -> int:
    """The delay value ``D = round(18000 / hz)``.

    Raises
    ------
    InputTypeError
        ``hz`` is not a real number.
    InputError
        ``hz`` is not finite and positive, or ``D`` falls outside 1..0xFFFF
        (rates below about 0.275 Hz or above 36 kHz).
    """
    hz = positive("hz", hz)
    d = round(CLOCK_HZ / hz)
    if not 1 <= d <= 0xFFFF:
        raise InputError(
            "hz",
            f"{hz} Hz needs delay {d}, outside 1..0xFFFF "
            f"(rates {CLOCK_HZ / 0xFFFF:.4f}..{CLOCK_HZ} Hz)",
        )
    return d


def rate_for_delay(d: int) -> float:
    """The sample rate, Hz, that delay value ``d`` gives."""
    return CLOCK_HZ / integer("d", d, lo=1, hi=0xFFFF)


def rate(hz: float) -> bytes:
    """``d`` + 4 hex digits of ``round(18000 / hz)`` (``rate(200) == b"d005A"``)."""
    return b"d%04X" % delay_for_rate(hz)


def init_string(rate_hz: float = 1.0, n_channels: int | None = None, power_mask: int = 3) -> bytes:
    """The configuration the thesis sends at connect, for any rate and channel count.

    ``!`` stop, ``p3`` both power outputs on, ``a`` ASCII mode, the channel
    count if given, ``d`` + delay, and the thesis's trailing newline (which
    has no documented meaning). ``init_string(1.0) == b"!p3ad4650\\n"``.
    """
    parts = [stop(), power(power_mask), ascii_mode()]
    if n_channels is not None:
        parts.append(channels(n_channels))
    parts += [rate(rate_hz), b"\n"]
    return b"".join(parts)


# -- frames --------------------------------------------------------------------------
def raw_to_volts(raw: int) -> float:
    """0x0000 -> 0 V, 0xFFFF -> 5 V."""
    return raw * VREF / FULL_SCALE


def volts_to_raw(volts: float) -> int:
    """The nearest raw value of ``volts``, clipped to 0..0xFFFF (NaN reads as 0)."""
    if math.isnan(volts):
        return 0
    # Clipped to 0..VREF before scaling: a huge value (1e308 V) scaled first would overflow
    # to infinity, which round() refuses.
    return round(min(max(volts, 0.0), VREF) / VREF * FULL_SCALE)


@dataclass(frozen=True)
class Sample:
    """One Full ASCII frame.

    Attributes
    ----------
    sequence : int
        The frame's sequence number, 0..0xFFFF.
    values : tuple of int
        Raw 16-bit values, in channel order.
    volts : tuple of float
        ``values * 5 / 65535``.
    """

    sequence: int
    values: tuple[int, ...]
    volts: tuple[float, ...]

    @classmethod
    def from_values(cls, sequence: int, values: tuple[int, ...]) -> Sample:
        """A sample whose volts are computed from its raw values."""
        return cls(sequence, tuple(values), tuple(raw_to_volts(v) for v in values))


def encode_frame(
    sequence: int, values: tuple[int, ...] | list[int], *, sep: bytes = b" ", end: bytes = b"\n\r"
) -> bytes:
    """A Full ASCII frame, ``-SSSS 1111 2222 \\n\\r`` (the inverse of the parser)."""
    sequence = integer("sequence", sequence, lo=0, hi=0xFFFF)
    if not isinstance(values, tuple | list):
        raise InputTypeError("values", f"expected a tuple or list, got {type(values).__name__}")
    if not 1 <= len(values) <= MAX_CHANNELS:
        raise InputError("values", f"must hold 1..{MAX_CHANNELS} values, got {len(values)}")
    values = [integer("values", v, lo=0, hi=FULL_SCALE) for v in values]
    body = sep.join(b"%04X" % v for v in values)
    return b"-%04X" % sequence + sep + body + sep + end


class AdcFrameParser:
    """Cuts Full ASCII frames out of a BlueSentry byte stream.

    Lines end at any ``\\r`` or ``\\n`` (so ``\\n\\r``, ``\\r\\n``, ``\\r`` and
    ``\\n`` all work; empty lines are skipped). Idle ``?`` prompts and blanks
    around a frame are ignored. Every other line that is not a frame -- or,
    if ``channels`` is given, a frame with another channel count -- counts
    in :attr:`bad_lines`; nothing is ever raised. If a line holds junk and then a
    frame (a frame cut short and the next one), the junk is a bad line and the
    frame still counts. A line longer than
    ``MAX_LINE`` bytes is discarded (counted once) up to its end. Decisions
    depend only on the bytes so far, so feeding byte by byte or in any chunks
    gives the same samples and counts.

    Sequence numbers are 16 bit and roll over (0xFFFF -> 0x0000; 0xFFFF -> 1 is
    also accepted as gap-free, since the manual says they "start at 1"). A
    forward jump of ``k`` adds ``k - 1`` to :attr:`lost_samples`; a jump of
    half the range or more (a restart, a repeated frame) counts in
    :attr:`resyncs` instead.

    Parameters
    ----------
    channels : int, optional
        Expected values per frame; default any of 1..8.

    Attributes
    ----------
    samples, bad_lines, lost_samples, resyncs : int
    """

    def __init__(self, channels: int | None = None) -> None:
        if channels is not None:
            channels = integer("channels", channels, lo=1, hi=MAX_CHANNELS)
        self.channels = channels
        self._line = bytearray()
        self._discarding = False
        self._last: int | None = None
        self.samples = 0
        self.bad_lines = 0
        self.lost_samples = 0
        self.resyncs = 0

    @property
    def pending(self) -> int:
        """Bytes of an unfinished line held."""
        return len(self._line)

    def reset(self) -> None:
        """Forget the unfinished line and the last sequence number (counters stay)."""
        self._line.clear()
        self._discarding = False
        self._last = None

    def feed(self, data: bytes) -> list[Sample]:
        """Add bytes; return the samples whose lines they complete, in order."""
        out: list[Sample] = []
        if not isinstance(data, bytes | bytearray | memoryview):
            raise InputTypeError("data", f"expected bytes, got {type(data).__name__}")
        data = bytes(data)
        start, n = 0, len(data)
        while start < n:
            m = _EOL.search(data, start)
            end = n if m is None else m.start()
            if not self._discarding:
                seg = data[start:end]
                if not self._line:
                    seg = seg.lstrip(_LEAD)
                self._line += seg
                if len(self._line) > MAX_LINE:
                    self.bad_lines += 1
                    self._line.clear()
                    self._discarding = True
            if m is None:
                break
            if not self._discarding:
                self._finish(out)
            self._line.clear()
            self._discarding = False
            start = end + 1
        return out

    def _finish(self, out: list[Sample]) -> None:
        line = bytes(self._line).rstrip(_TRAIL)
        if not line:
            return
        m = _FRAME.fullmatch(line)
        if m is None:
            # Junk and then a frame on one line (a frame cut short, garbage without a
            # line end): the junk is one bad line, the frame after it still counts.
            self.bad_lines += 1
            i = line.rfind(b"-")
            m = _FRAME.fullmatch(line, i) if i > 0 else None
            if m is None:
                return
        values = tuple(int(v, 16) for v in _VALUE.findall(m.group(2)))
        if self.channels is not None and len(values) != self.channels:
            self.bad_lines += 1
            return
        seq = int(m.group(1), 16)
        if self._last is not None:
            jump = (seq - self._last) % SEQUENCE_MODULO
            if self._last == 0xFFFF and seq == 1:
                jump = 1
            if 0 < jump < SEQUENCE_MODULO // 2:
                self.lost_samples += jump - 1
            else:  # a repeated frame (0) or half the range or more: a restart, not lost data
                self.resyncs += 1
        self._last = seq
        self.samples += 1
        out.append(Sample.from_values(seq, values))
