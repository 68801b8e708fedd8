"""How to take the pings that :func:`~nimscore.semantic.bed.bed_reflectivity` reads.

Two rules, from the reading's own needs (``docs/sediment.md`` sections 3-4 of the shared
project notes), not from any simulator:

* **Range.** The reading needs the bed-surface-bed multiple at ``2 D + h`` and, when the
  first echo clips, the next one at ``3 D + 2 h`` (``D`` the head-to-bed range, ``h`` the
  head's depth below the surface), each with its tail (up to a quarter of its range) and a
  pulse: :func:`sediment_range_m` is the smallest 852 range that holds
  :data:`RANGE_MARGIN` times ``3 D + 2 h`` plus :data:`RANGE_PAD_M`, else the one that
  holds the first multiple that way, else the longest.
* **Gain.** A clipped echo is a bound, not a reading, and a bed too weak to find is no
  reading at all; the multiple's ratio does not depend on the gain. While the first bed
  echo clips (``"saturated"``, without a reading from the next pair of echoes),
  :func:`retake_gain` asks for the pings again :data:`GAIN_STEP_DB` lower, down to 0 dB;
  while no bed is found, that much higher, up to :data:`MAX_GAIN_DB`; never at a gain
  already tried.

Examples
--------
>>> sediment_range_m(3.0, 0.2)
20
>>> sediment_range_m(9.0, 0.3)
40
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence

from .. import validate
from ..devices.sonar852.codec import RANGES_M
from .bed import BedEstimate

__all__ = [
    "GAIN_STEP_DB",
    "MAX_GAIN_DB",
    "RANGE_MARGIN",
    "RANGE_PAD_M",
    "retake_gain",
    "sediment_range_m",
]

#: Range needed per metre of the last echo's range (its tail: a quarter; and slack).
RANGE_MARGIN = 1.3
#: ... plus this much (m): the pulse and the margins of the windows.
RANGE_PAD_M = 0.3
#: Gain step (dB) between retakes.
GAIN_STEP_DB = 6.0
#: Highest start gain a retake asks for (dB; the 852 takes 0..40).
MAX_GAIN_DB = 24.0


def sediment_range_m(
    water_depth_m: float, head_depth_m: float, ranges: Sequence[int] = RANGES_M
) -> int:
    """The 852 range for the sediment pings at a position (module docstring).

    Parameters
    ----------
    water_depth_m : float
        Water depth at the position (m), ``>= head_depth_m``.
    head_depth_m : float
        The transducer's depth below the surface (m).
    ranges : sequence of int
        The range settings to choose from (default: the 852's).

    Returns
    -------
    int
        The range setting (m).

    Raises
    ------
    InputError
        A depth that is negative or not finite, or a head below the bed.
    """
    depth = validate.nonnegative("water_depth_m", water_depth_m)
    head = validate.in_range("head_depth_m", head_depth_m, 0.0, depth)
    d = depth - head
    for last in (3 * d + 2 * head, 2 * d + head):
        need = RANGE_MARGIN * last + RANGE_PAD_M
        fit = [r for r in ranges if r >= need]
        if fit:
            return int(min(fit))
    return int(max(ranges))


def retake_gain(
    estimate: BedEstimate, gain_db: float, tried: Collection[float] = ()
) -> float | None:
    """The start gain to take the pings again at, or None when they will do.

    Parameters
    ----------
    estimate : BedEstimate
        The reading of the pings taken at ``gain_db``.
    gain_db : float
        Their start gain (dB).
    tried : collection of float
        Gains already tried at this position (never asked for again).

    Returns
    -------
    float or None
        ``gain_db - GAIN_STEP_DB`` (at least 0) while the first echo clipped and no later
        pair of echoes gave a reading; ``gain_db + GAIN_STEP_DB`` (at most
        :data:`MAX_GAIN_DB`) while no bed was found; None otherwise, or when that gain
        was tried or is no change.

    Examples
    --------
    >>> nan = float("nan")
    >>> clipped = BedEstimate(nan, -float("inf"), -3.0, nan, nan, 1.0, 1.0, 0.1, 10,
    ...                       frozenset({"saturated", "tvg_assumed"}))
    >>> retake_gain(clipped, 10.0), retake_gain(clipped, 4.0), retake_gain(clipped, 0.0)
    (4.0, 0.0, None)
    >>> none = BedEstimate(nan, nan, nan, nan, nan, nan, nan, nan, 10,
    ...                    frozenset({"no_bed", "no_multiple", "tvg_assumed"}))
    >>> retake_gain(none, 4.0), retake_gain(none, 4.0, tried=(10.0,)), retake_gain(none, 24.0)
    (10.0, None, None)
    """
    gain = validate.in_range("gain_db", gain_db, 0.0, 40.0)
    if "saturated" in estimate.flags and "third_echo" not in estimate.flags:
        nxt = max(0.0, gain - GAIN_STEP_DB)
    elif "no_bed" in estimate.flags:
        nxt = min(MAX_GAIN_DB, gain + GAIN_STEP_DB)
    else:
        return None
    if nxt == gain or any(math.isclose(nxt, float(t)) for t in tried):
        return None
    return nxt
