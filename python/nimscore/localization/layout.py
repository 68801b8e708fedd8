"""Where the magnets sit on the calibration cable, for either code.

Physical layouts
----------------
``code="gray"`` (the seed's cable, §3.3)
    Marker ``i`` at ``i * spacing_m`` carries the start bit and then the
    ``n``-bit Gray word ``i``: ``n + 1`` bit slots, ``bit_length_m`` apart
    (the seed's ``bitlength = 0.015``), going up the cable from the marker's
    position. Slot 0 (the start bit) always holds a magnet; slot ``j`` holds one
    when bit ``j`` of the word is ``'1'``. ``n`` is the fewest bits for the
    number of markers. Only markers whose last slot lies on the cable
    (``<= length_m``) are placed.
``code="debruijn"``
    One bit per slot, slots ``spacing_m`` apart, the bits those of
    :func:`~nimscore.localization.codes.debruijn` of the smallest sufficient
    order. A slot is self-clocking: a ``'0'`` is a single magnet at the slot's
    position, a ``'1'`` is that magnet plus a second one ``bit_length_m``
    further up. So every slot is seen (a run of zeros is not a run of nothing
    that only odometry could count), and any ``order`` consecutive slots give
    the absolute position.

Examples
--------
>>> lay = CableLayout(15.0, 5.0)
>>> [(m.position_m, m.code) for m in lay.markers()]
[(0.0, '00'), (5.0, '01'), (10.0, '11')]
>>> lay.magnet_positions().round(3).tolist()
[0.0, 5.0, 5.03, 10.0, 10.015, 10.03]
>>> db = CableLayout(20.0, 5.0, code="debruijn")
>>> db.sequence, db.magnet_positions().round(3).tolist()
('0011', [0.0, 5.0, 10.0, 10.015, 15.0, 15.015])
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError
from .codes import (
    LookupTable,
    code_bits_for,
    debruijn,
    debruijn_order_for,
    gray_codes,
    with_start_bit,
)

__all__ = ["CODES", "MAX_MARKERS", "CableLayout", "Marker"]

CODES = ("gray", "debruijn")

#: Most markers (Gray) or slots (De Bruijn) a layout may have.
MAX_MARKERS = 1 << 16


@dataclass(frozen=True)
class Marker:
    """One coded marker (Gray) or slot (De Bruijn).

    Attributes
    ----------
    position_m : float
        Metres along the cable of its first slot (the start bit, or the clock magnet).
    code : str
        The Gray word without the start bit, or the slot's bit ``'0'`` / ``'1'``.
    """

    position_m: float
    code: str


class CableLayout:
    """Magnet positions along a calibration cable coded by Gray markers or a De Bruijn sequence.

    Parameters
    ----------
    length_m : float
        Cable (transect) length, metres.
    spacing_m : float
        Distance between markers (Gray) or slots (De Bruijn), metres; must
        exceed the marker's own length plus one bit slot, and give at most
        :data:`MAX_MARKERS` markers.
    code : {"gray", "debruijn"}
        The coding scheme; see the module docstring for the physical layout.
    bit_length_m : float
        Distance between neighbouring bit slots (the seed's 0.015 m).

    Attributes
    ----------
    n_bits : int
        Gray code bits (without the start bit) or the De Bruijn order.
    marker_length_m : float
        From a marker's first slot to its last possible magnet.
    sequence : str or None
        The De Bruijn bits in slot order (None for Gray).
    table : LookupTable or None
        The Gray lookup table (None for De Bruijn).
    """

    def __init__(
        self,
        length_m: float,
        spacing_m: float,
        code: str = "gray",
        bit_length_m: float = 0.015,
    ) -> None:
        self.length_m = validate.positive("length_m", length_m)
        self.spacing_m = validate.positive("spacing_m", spacing_m)
        self.bit_length_m = validate.positive("bit_length_m", bit_length_m)
        if code not in CODES:
            raise InputError("code", f"must be one of {CODES}, got {code!r}")
        self.code = code
        count0 = math.floor(self.length_m / self.spacing_m + 1e-9) + 1
        if count0 > MAX_MARKERS:
            # the tables are built in memory: refuse before allocating millions of codes
            raise InputError(
                "spacing_m",
                f"{self.spacing_m} m over {self.length_m} m gives {count0} markers, "
                f"more than {MAX_MARKERS}",
            )
        if code == "gray":
            self.n_bits = code_bits_for(count0)
            self.marker_length_m = self.n_bits * self.bit_length_m
        else:
            self.n_bits = debruijn_order_for(count0)
            self.marker_length_m = self.bit_length_m
        if self.spacing_m <= self.marker_length_m + self.bit_length_m:
            raise InputError(
                "spacing_m",
                f"{self.spacing_m} m leaves no room between markers "
                f"{self.marker_length_m:.3f} m long",
            )
        room = self.length_m - self.marker_length_m
        if room < 0:
            raise InputError("length_m", f"is shorter than one marker ({self.marker_length_m} m)")
        count = math.floor(room / self.spacing_m + 1e-9) + 1
        self._positions = [i * self.spacing_m for i in range(count)]
        if code == "gray":
            self._codes = gray_codes(self.n_bits)[:count]
            self.sequence: str | None = None
            self.table: LookupTable | None = LookupTable(
                zip(self._positions, self._codes, strict=True)
            )
        else:
            self.sequence = debruijn(self.n_bits)[:count]
            self._codes = list(self.sequence)
            self.table = None

    def __repr__(self) -> str:
        return (
            f"CableLayout(length_m={self.length_m}, spacing_m={self.spacing_m}, "
            f"code={self.code!r}, bit_length_m={self.bit_length_m})"
        )

    def __len__(self) -> int:
        return len(self._positions)

    def markers(self) -> list[Marker]:
        """The markers (Gray) or slots (De Bruijn) in order along the cable."""
        return [Marker(p, c) for p, c in zip(self._positions, self._codes, strict=True)]

    def slot_bits(self, index: int) -> str:
        """The bit slots of marker ``index`` in order up the cable (``'1'`` = magnet)."""
        code = self._codes[index]
        return with_start_bit(code) if self.code == "gray" else "1" + code

    def magnet_positions(self) -> np.ndarray:
        """Metres along the cable of every magnet, increasing.

        Examples
        --------
        >>> CableLayout(70.0, 5.0).magnet_positions().size
        43
        """
        out = []
        for i, p in enumerate(self._positions):
            for j, b in enumerate(self.slot_bits(i)):
                if b == "1":
                    out.append(p + j * self.bit_length_m)
        return np.asarray(out, dtype=np.float64)

    def fix_distance_m(self) -> float:
        """Worst-case travel from an unknown position to the first absolute fix."""
        reads = 1 if self.code == "gray" else self.n_bits
        return reads * self.spacing_m + self.marker_length_m

    def summary(self) -> dict[str, Any]:
        """Numbers of this layout: spacing, markers, bits, magnets, update and fix distances."""
        return {
            "code": self.code,
            "marker_spacing_m": self.spacing_m,
            "markers": len(self),
            "code_bits": self.n_bits,
            "bits_per_marker": self.n_bits + 1 if self.code == "gray" else 1,
            "marker_length_m": round(self.marker_length_m, 6),
            "magnets": int(self.magnet_positions().size),
            "update_distance_m": self.spacing_m,
            "fix_distance_m": round(self.fix_distance_m(), 6),
        }

    def report(self) -> dict[str, Any]:
        """Both codes on this cable: marker spacing, update distance and magnets needed.

        ``update_distance_m`` is the travel between absolute position updates
        once the position is known (every marker, or every slot); ``fix_distance_m``
        the worst-case travel from an unknown position (power loss) to the first
        fix: one Gray marker, but ``order`` De Bruijn slots. ``debruijn_same_magnets``
        is a De Bruijn cable with the slot spacing (a multiple of 0.01 m) that
        spends no more magnets than the Gray cable.

        Examples
        --------
        >>> r = CableLayout(70.0, 5.0).report()
        >>> r["gray"]["bits_per_marker"], r["gray"]["update_distance_m"], r["debruijn"]["code_bits"]
        (5, 5.0, 4)
        """
        gray = CableLayout(self.length_m, self.spacing_m, "gray", self.bit_length_m)
        db = CableLayout(self.length_m, self.spacing_m, "debruijn", self.bit_length_m)
        budget = gray.magnet_positions().size
        same = db
        cm = round(self.spacing_m * 100)
        low, high = 1, cm  # spacing in cm; magnets grow as spacing shrinks
        while low < high:
            mid = (low + high) // 2
            try:
                cand = CableLayout(self.length_m, mid / 100, "debruijn", self.bit_length_m)
            except InputError:
                low = mid + 1
                continue
            if cand.magnet_positions().size <= budget:
                high = mid
            else:
                low = mid + 1
        if low < cm:
            same = CableLayout(self.length_m, low / 100, "debruijn", self.bit_length_m)
        return {
            "length_m": self.length_m,
            "bit_length_m": self.bit_length_m,
            "gray": gray.summary(),
            "debruijn": db.summary(),
            "debruijn_same_magnets": same.summary(),
        }
