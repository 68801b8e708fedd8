"""Marker codes for the calibration cable (seed §3.3, appendix A.3).

* **Gray code with a start bit** (the seed's scheme). Marker ``i`` carries the
  ``i``-th word of the reflected ``n``-bit Gray code, preceded by a start bit
  ``'1'`` so that a marker is never invisible (code ``000...``) and the decoder
  knows where it begins: ``n + 1`` bits for ``2**n`` markers. Neighbouring
  markers differ in one bit.
* **Lookup table** (the seed's ``hall_lookup.txt``): one ``position<TAB>code``
  line per marker; each code maps to ``(previous, position, next)`` so that a
  decoded marker can be checked against the one seen before it.
* **De Bruijn sequence**: one bit per cable slot; every window of ``order``
  consecutive bits is unique, so any ``order`` consecutive slots give the
  absolute position, and :class:`SequenceTracker` then follows the sequence slot
  by slot, tolerating one misread bit.

Examples
--------
>>> gray_codes(3)
['000', '001', '011', '010', '110', '111', '101', '100']
>>> with_start_bit('011')
'1011'
>>> bits_needed(70.0, 5.0)       # the seed's example: 15 markers, 4 code bits + start bit
5
>>> s = debruijn(3)
>>> s, len({s[i:i + 3] for i in range(len(s) - 2)})
('0001011100', 8)
"""

from __future__ import annotations

import io
import logging
import math
import numbers
import os
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .. import validate
from .._files import read_regular, write_atomic
from ..errors import FormatError, InputError, InputTypeError

#: Largest Hall lookup file :func:`read_lookup` reads (a real one is a few kB).
MAX_LOOKUP_BYTES = 16 << 20

__all__ = [
    "LookupEntry",
    "LookupTable",
    "SequenceTracker",
    "bits_needed",
    "code_bits_for",
    "debruijn",
    "debruijn_order_for",
    "gray_codes",
    "hamming",
    "read_lookup",
    "strip_start_bit",
    "with_start_bit",
    "write_lookup",
]

log = logging.getLogger(__name__)

_MAX_BITS = 24


def _is_bits(code: object) -> bool:
    return isinstance(code, str) and len(code) > 0 and set(code) <= {"0", "1"}


def _path(name: str, value: object) -> str | os.PathLike[str]:
    """A file name (``str`` or path-like); an ``int`` would be taken as a file descriptor."""
    if isinstance(value, (str, os.PathLike)):
        return value
    raise InputTypeError(name, f"must be a file name (str or PathLike), not {type(value).__name__}")


def gray_codes(n_bits: int) -> list[str]:
    """The reflected binary Gray code of ``n_bits`` bits, in order.

    Parameters
    ----------
    n_bits : int
        Bits per word, 1..24.

    Returns
    -------
    list of str
        ``2**n_bits`` bit strings; word ``i`` is ``i ^ (i >> 1)``, consecutive
        words differ in exactly one bit.

    Examples
    --------
    >>> gray_codes(2)
    ['00', '01', '11', '10']
    """
    n = validate.integer("n_bits", n_bits, lo=1, hi=_MAX_BITS)
    return [format(i ^ (i >> 1), f"0{n}b") for i in range(1 << n)]


def with_start_bit(code: str) -> str:
    """The marker bits of ``code``: the seed's start bit ``'1'`` followed by the code.

    Examples
    --------
    >>> with_start_bit('0000')
    '10000'
    """
    if not _is_bits(code):
        raise InputError("code", f"must be a non-empty string of 0 and 1, got {code!r}")
    return "1" + code


def strip_start_bit(bits: str) -> str:
    """The code inside marker ``bits`` (which must begin with the start bit ``'1'``).

    Examples
    --------
    >>> strip_start_bit('10110')
    '0110'
    """
    if not _is_bits(bits) or len(bits) < 2 or bits[0] != "1":
        raise InputError("bits", f"must be '1' followed by the code bits, got {bits!r}")
    return bits[1:]


def code_bits_for(n_markers: int) -> int:
    """Gray code bits needed for ``n_markers`` distinct markers (at least 1).

    Examples
    --------
    >>> code_bits_for(14), code_bits_for(16), code_bits_for(17)
    (4, 4, 5)
    """
    n = validate.integer("n_markers", n_markers, lo=1, hi=1 << _MAX_BITS)
    return max(1, math.ceil(math.log2(n)))


def bits_needed(length_m: float, spacing_m: float) -> int:
    """Bits per marker, start bit included, for a marker every ``spacing_m`` over ``length_m``.

    The seed (§3.3) gives ``log2(L / x) + 1``; counted exactly, a cable with
    markers at ``0, x, 2x, ...`` up to ``L`` has ``floor(L / x) + 1`` markers,
    which need ``ceil(log2(floor(L / x) + 1))`` Gray code bits plus the start
    bit. (The two agree on the seed's example; the exact count also covers
    ``L / x`` a power of two, where the seed's formula is one marker short.)

    Parameters
    ----------
    length_m, spacing_m : float
        Transect length and marker spacing, metres, both > 0.

    Returns
    -------
    int
        ``n + 1``: the code bits plus the start bit.

    Examples
    --------
    >>> bits_needed(70.0, 5.0), bits_needed(16.0, 1.0)
    (5, 6)
    """
    length = validate.positive("length_m", length_m)
    spacing = validate.positive("spacing_m", spacing_m)
    markers = math.floor(length / spacing + 1e-9) + 1
    return code_bits_for(markers) + 1


def hamming(a: str, b: str) -> int:
    """Number of differing bits between two equally long bit strings.

    Examples
    --------
    >>> hamming('0110', '0100')
    1
    """
    for name, value in (("a", a), ("b", b)):
        if not isinstance(value, str):
            raise InputTypeError(name, f"must be a bit string, got {type(value).__name__}")
    if len(a) != len(b):
        raise InputError("b", f"length {len(b)} differs from {len(a)}")
    return sum(x != y for x, y in zip(a, b, strict=True))


# --------------------------------------------------------------------------- lookup table


@dataclass(frozen=True)
class LookupEntry:
    """One marker of the lookup table with its neighbours along the cable.

    Attributes
    ----------
    previous : float or None
        Position of the marker before (lower position), None at the first.
    position : float
        Position of this marker, metres.
    next : float or None
        Position of the marker after, None at the last.
    """

    previous: float | None
    position: float
    next: float | None


class LookupTable:
    """Codes to positions, with previous / next neighbours (the seed's ``self.codes``).

    The seed's loader skipped the last line (``range(len(keys) - 1)``) and its
    last-entry branch could never run; here every marker is kept and the ends
    have ``None`` neighbours.

    Parameters
    ----------
    markers : iterable of (position, code)
        Positions (metres, distinct) and codes (bit strings, distinct, all of one
        length). They are sorted by position.

    Examples
    --------
    >>> t = LookupTable([(0.0, '00'), (5.0, '01'), (10.0, '11')])
    >>> t['01']
    LookupEntry(previous=0.0, position=5.0, next=10.0)
    >>> t.code_at(10.0), '10' in t
    ('11', False)
    """

    def __init__(self, markers: Iterable[tuple[float, str]]) -> None:
        items = sorted(_marker_items(markers), key=lambda pc: pc[0])
        if not items:
            raise InputError("markers", "is empty")
        width = len(items[0][1])
        for p, c in items:
            if not math.isfinite(p):
                raise InputError("markers", f"position {p!r} is not finite")
            if not _is_bits(c) or len(c) != width:
                raise InputError("markers", f"code {c!r} is not {width} bits of 0 and 1")
        positions = [p for p, _ in items]
        codes = [c for _, c in items]
        if len(set(codes)) != len(codes):
            raise InputError("markers", "codes are not unique")
        if len(set(positions)) != len(positions):
            raise InputError("markers", "positions are not unique")
        self.n_bits = width
        self.markers: list[tuple[float, str]] = items
        self._entries: dict[str, LookupEntry] = {}
        self._by_position: dict[float, str] = {}
        for i, (p, c) in enumerate(items):
            prev = positions[i - 1] if i > 0 else None
            nxt = positions[i + 1] if i + 1 < len(items) else None
            self._entries[c] = LookupEntry(prev, p, nxt)
            self._by_position[p] = c

    def __len__(self) -> int:
        return len(self.markers)

    def __contains__(self, code: object) -> bool:
        return isinstance(code, str) and code in self._entries

    def __getitem__(self, code: str) -> LookupEntry:
        if not isinstance(code, str):
            raise InputTypeError("code", f"must be a bit string, got {type(code).__name__}")
        try:
            return self._entries[code]
        except KeyError:
            raise InputError("code", f"{code!r} is not in the lookup table") from None

    def get(self, code: str) -> LookupEntry | None:
        """The entry of ``code``, or None (also for a ``code`` that is not a string)."""
        return self._entries.get(code) if isinstance(code, str) else None

    def code_at(self, position: float) -> str | None:
        """The code of the marker at ``position`` (exactly), or None."""
        return self._by_position.get(validate.real("position", position))

    def neighbour(self, position: float, direction: int) -> float | None:
        """Position of the next marker from ``position`` in ``direction`` (+1 / -1)."""
        direction = _direction(direction)
        code = self.code_at(position)
        if code is None:
            return None
        e = self._entries[code]
        return e.next if direction > 0 else e.previous


def _direction(value: object) -> int:
    """``value`` as +1 or -1 (an int or a float equal to one), else InputError."""
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        if value == 1:
            return 1
        if value == -1:
            return -1
    raise InputError("direction", f"must be +1 or -1, got {value!r}")


def _marker_items(markers: Iterable[tuple[float, str]]) -> list[tuple[float, str]]:
    """``(position, code)`` pairs checked: a real position and a string code each."""
    try:
        rows = list(markers)
    except TypeError:
        raise InputTypeError(
            "markers", f"must be an iterable of (position, code), got {type(markers).__name__}"
        ) from None
    out = []
    for row in rows:
        if not (isinstance(row, (tuple, list)) and len(row) == 2):
            raise InputTypeError("markers", f"each marker must be (position, code), got {row!r}")
        p, c = row
        if not isinstance(c, str):
            raise InputTypeError("markers", f"code {c!r} is not a string")
        out.append((validate.real("markers", p), c))
    return out


def write_lookup(path: str | os.PathLike[str], markers: Iterable[tuple[float, str]]) -> None:
    """Write the seed's lookup file: one ``position<TAB>code`` line per marker.

    Positions are written with ``repr`` so that they read back exactly.

    Examples
    --------
    >>> import os, pathlib, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), 'hall_lookup.txt')
    >>> write_lookup(p, [(0.0, '000'), (5.0, '001')])
    >>> pathlib.Path(p).read_text()
    '0.0\\t000\\n5.0\\t001\\n'
    >>> read_lookup(p)['001'].previous
    0.0
    """
    path = _path("path", path)
    table = markers if isinstance(markers, LookupTable) else LookupTable(markers)
    text = "".join(f"{p!r}\t{c}\n" for p, c in table.markers)
    write_atomic(path, text.encode("ascii"))  # atomic; refuses a symlink or device


def read_lookup(path: str | os.PathLike[str]) -> LookupTable:
    """Read a lookup file written by :func:`write_lookup` (or by hand, as in the seed).

    Blank lines and lines starting with ``#`` are skipped. Positions may be
    integers (the seed's) or decimals.

    Raises
    ------
    FormatError
        On a line that is not ``position<TAB>code``, a code of another length,
        or a repeated code or position; the message names the line number.
    """
    path = _path("path", path)
    markers: list[tuple[float, str]] = []
    seen_codes: dict[str, int] = {}
    seen_pos: dict[float, int] = {}
    width: int | None = None
    text = read_regular(path, limit=MAX_LOOKUP_BYTES).decode("ascii", errors="replace")
    for lineno, raw in enumerate(io.StringIO(text, newline=None), 1):  # as a text file reads
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split("\t")
        if len(fields) != 2:
            raise FormatError(f"{path}:{lineno}: expected 'position<TAB>code', got {line!r}")
        pos_s, code = fields[0].strip(), fields[1].strip()
        try:
            pos = float(pos_s)
        except ValueError:
            raise FormatError(f"{path}:{lineno}: bad position {pos_s!r}") from None
        if not math.isfinite(pos):
            raise FormatError(f"{path}:{lineno}: position {pos_s!r} is not finite")
        if not _is_bits(code):
            raise FormatError(f"{path}:{lineno}: code {code!r} is not a string of 0 and 1")
        if width is None:
            width = len(code)
        elif len(code) != width:
            raise FormatError(f"{path}:{lineno}: code {code!r} is not {width} bits long")
        if code in seen_codes:
            raise FormatError(f"{path}:{lineno}: code {code} repeats line {seen_codes[code]}")
        if pos in seen_pos:
            raise FormatError(f"{path}:{lineno}: position {pos_s} repeats line {seen_pos[pos]}")
        seen_codes[code] = lineno
        seen_pos[pos] = lineno
        markers.append((pos, code))
    if not markers:
        raise FormatError(f"{path}: no markers")
    return LookupTable(markers)


# --------------------------------------------------------------------------- De Bruijn


def debruijn(order: int) -> str:
    """A binary De Bruijn sequence of ``order``, written out for a linear cable.

    The cyclic sequence B(2, order) (the standard Lyndon-word construction, so
    the lexicographically smallest) followed by its first ``order - 1`` bits:
    ``2**order + order - 1`` bits in which each of the ``2**order`` windows of
    ``order`` consecutive bits occurs exactly once.

    Parameters
    ----------
    order : int
        Window length, 1..20.

    Examples
    --------
    >>> debruijn(2)
    '00110'
    """
    n = validate.integer("order", order, lo=1, hi=20)
    a = [0] * (2 * n)
    out: list[int] = []

    def db(t: int, p: int) -> None:
        if t > n:
            if n % p == 0:
                out.extend(a[1 : p + 1])
        else:
            a[t] = a[t - p]
            db(t + 1, p)
            for j in range(a[t - p] + 1, 2):
                a[t] = j
                db(t + 1, t)

    db(1, 1)
    cyclic = "".join(map(str, out))
    return cyclic + cyclic[: n - 1]


def debruijn_order_for(n_slots: int) -> int:
    """Smallest order whose written-out De Bruijn sequence covers ``n_slots`` slots.

    Examples
    --------
    >>> debruijn_order_for(14), debruijn_order_for(20)
    (4, 5)
    """
    n = validate.integer("n_slots", n_slots, lo=1, hi=1 << 20)
    order = 1
    while (1 << order) + order - 1 < n:
        order += 1
    return order


class SequenceTracker:
    """Absolute position on a De Bruijn cable from the bits read while moving.

    **Acquisition**: once ``order`` consecutive slots have been read in one
    direction, their window gives the slot index. **Tracking**: each further bit
    moves the hypothesis one slot in the direction of travel (back onto the same
    slot after a reversal). A bit that disagrees with the sequence at the
    expected slot is taken as a misread: the hypothesis is kept. A second
    disagreement within the last ``order`` bits drops the hypothesis and the
    tracker re-acquires from the next ``order`` bits. A missed slot (not read at all)
    shows up as such disagreements within about ``order`` slots.

    Parameters
    ----------
    sequence : str
        The cable's bits in slot order (slot 0 first); every window of
        ``order`` bits must be unique.
    order : int
        Window length.

    Examples
    --------
    >>> t = SequenceTracker(debruijn(3), 3)
    >>> [t.push(b, +1) for b in '101']      # slots 3, 4, 5 of '0001011100'
    [None, None, 5]
    >>> t.push('1', +1), t.push('0', +1), t.push('0', +1)   # slot 7 is '1': a misread, kept
    (6, 7, 8)
    >>> t.last_corrected
    False
    """

    def __init__(self, sequence: str, order: int) -> None:
        if not _is_bits(sequence):
            raise InputError("sequence", "must be a non-empty string of 0 and 1")
        self.order = validate.integer("order", order, lo=1, hi=20)
        if len(sequence) < self.order:
            raise InputError("sequence", f"is shorter than order {self.order}")
        self.sequence = sequence
        self._index: dict[str, int] = {}
        for i in range(len(sequence) - self.order + 1):
            w = sequence[i : i + self.order]
            if w in self._index:
                raise InputError(
                    "sequence", f"window {w} occurs twice (slots {self._index[w]}, {i})"
                )
            self._index[w] = i
        self.reset()

    def reset(self) -> None:
        """Forget the position and the bits read."""
        self.slot: int | None = None
        self.direction = 0
        self._bits: list[str] = []  # bits read since the last reversal, in time order
        self._mismatch: list[bool] = []  # per tracked bit: disagreed with the sequence
        self.last_corrected = False

    def _acquire(self) -> int | None:
        if len(self._bits) < self.order:
            return None
        w = "".join(self._bits[-self.order :])
        if self.direction > 0:
            start = self._index.get(w)
            return None if start is None else start + self.order - 1
        return self._index.get(w[::-1])

    def push(self, bit: str, direction: int) -> int | None:
        """Read one slot's bit while moving in ``direction`` (+1 up the cable, -1 down).

        Returns
        -------
        int or None
            The slot index just read, or None while the position is unknown.
        """
        if not (isinstance(bit, str) and bit in ("0", "1")):
            raise InputError("bit", f"must be '0' or '1', got {bit!r}")
        direction = _direction(direction)
        reversed_ = self.direction != 0 and direction != self.direction
        if reversed_:
            # the slot read last is read again first; windows restart in the new direction
            self._bits = []
        self.direction = direction
        self._bits.append(bit)
        self._bits = self._bits[-(2 * self.order) :]
        self.last_corrected = False
        if self.slot is not None:
            expected = self.slot if reversed_ else self.slot + direction
            if 0 <= expected < len(self.sequence):
                bad = self.sequence[expected] != bit
                self._mismatch = ([*self._mismatch, bad])[-self.order :]
                if not bad or sum(self._mismatch) <= 1:
                    self.slot = expected
                    self.last_corrected = bad
                    if bad:
                        log.debug("slot %d: read %s, kept as a misread", expected, bit)
                    return self.slot
            log.info("De Bruijn tracking lost near slot %s; re-acquiring", self.slot)
            self.slot = None
            self._mismatch = []
            self._bits = []  # the window would hold the misreads: start afresh
            return None
        self.slot = self._acquire()
        if self.slot is not None:
            self._mismatch = []
        return self.slot

    def window(self) -> str | None:
        """The ``order`` bits of the sequence ending at the current slot, in slot order."""
        if self.slot is None:
            return None
        if self.direction > 0:
            lo = max(0, self.slot - self.order + 1)
            return self.sequence[lo : self.slot + 1]
        return self.sequence[self.slot : self.slot + self.order]
