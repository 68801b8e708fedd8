"""Horizontal localization on the calibration cable (seed chapter 3, appendix A.3).

* :mod:`~nimscore.localization.codes` -- Gray codes with the seed's start bit,
  the ``position<TAB>code`` lookup file, De Bruijn sequences and their tracker;
* :mod:`~nimscore.localization.layout` -- :class:`CableLayout`, where the
  magnets sit, and the comparison of the two codes on one cable;
* :mod:`~nimscore.localization.hall` -- :class:`HallDecoder`, the streaming
  decoder of the two Hall switches (by default the seed's housing: both at one
  position, facing each other across the cable, direction from the commanded
  signed speed, + up the cable);
* :mod:`~nimscore.localization.calibrate` -- ticks per metre, slips, recovery
  after a power loss, and the sag error bound.

Examples
--------
>>> from nimscore.localization import CableLayout, sag_error_percent
>>> CableLayout(70.0, 5.0).report()["gray"]["bits_per_marker"]
5
>>> round(sag_error_percent(70.0, 7.0), 2)
0.99
"""

from __future__ import annotations

from .calibrate import Calibration, fit_ticks_per_metre, recover_position, sag_error_percent
from .codes import (
    LookupEntry,
    LookupTable,
    SequenceTracker,
    bits_needed,
    code_bits_for,
    debruijn,
    debruijn_order_for,
    gray_codes,
    hamming,
    read_lookup,
    strip_start_bit,
    with_start_bit,
    write_lookup,
)
from .hall import Detection, HallDecoder
from .layout import CODES, CableLayout, Marker

__all__ = [
    "CODES",
    "CableLayout",
    "Calibration",
    "Detection",
    "HallDecoder",
    "LookupEntry",
    "LookupTable",
    "Marker",
    "SequenceTracker",
    "bits_needed",
    "code_bits_for",
    "debruijn",
    "debruijn_order_for",
    "fit_ticks_per_metre",
    "gray_codes",
    "hamming",
    "read_lookup",
    "recover_position",
    "sag_error_percent",
    "strip_start_bit",
    "with_start_bit",
    "write_lookup",
]
