"""How to take the pings that :func:`~nimscore.semantic.bed.bed_reflectivity` reads.

Two rules, from the reading's own needs (``docs/sediment.md`` sections 3-4 of the shared
project notes), not from any simulator:

* **Range.** The reading needs the bed-surface-bed multiple at ``2 D + h`` and, when the
  first echo clips, the next one at ``3 D + 2 h`` (``D`` the head-to-bed range, ``h`` the
  head's depth below the surface), each with its tail (up to a quarter of its range) and a
  pulse: :func:`sediment_range_m` is the smallest 852 range that holds
  :data:`RANGE_MARGIN` times ``3 D + 2 h`` plus :data:`RANGE_PAD_M`, else the one that
  holds the first multiple that way, else the longest.
* **Gain.** A clipped echo is a bound, not a reading. While the first bed echo clips
  (``"saturated"``, without a reading from the next pair of echoes), :func:`retake_gain`
  asks for the pings again :data:`GAIN_STEP_DB` lower (the multiple's ratio does not
  depend on the gain), down to 0 dB.

Examples
--------
>>> sediment_range_m(3.0, 0.2)
20
>>> sediment_range_m(9.0, 0.3)
40
"""

from __future__ import annotations

from collections.abc import Sequence

from .. import validate
from ..devices.sonar852.codec import RANGES_M
from .bed import BedEstimate

__all__ = ["GAIN_STEP_DB", "RANGE_MARGIN", "RANGE_PAD_M", "retake_gain", "sediment_range_m"]

#: Range needed per metre of the last echo's range (its tail: a quarter; and slack).
RANGE_MARGIN = 1.3
#: ... plus this much (m): the pulse and the margins of the windows.
RANGE_PAD_M = 0.3
#: Gain step (dB) between retakes of clipped pings.
GAIN_STEP_DB = 6.0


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


def retake_gain(estimate: BedEstimate, gain_db: float) -> float | None:
    """The start gain to take the pings again at, or None when they will do.

    Parameters
    ----------
    estimate : BedEstimate
        The reading of the pings taken at ``gain_db``.
    gain_db : float
        Their start gain (dB).

    Returns
    -------
    float or None
        ``gain_db - GAIN_STEP_DB`` (at least 0) while the first echo clipped and no
        later pair of echoes gave a reading; None otherwise, or at 0 dB already.

    Examples
    --------
    >>> nan = float("nan")
    >>> clipped = BedEstimate(nan, -float("inf"), -3.0, nan, nan, 1.0, 1.0, 0.1, 10,
    ...                       frozenset({"saturated", "tvg_assumed"}))
    >>> retake_gain(clipped, 10.0), retake_gain(clipped, 4.0), retake_gain(clipped, 0.0)
    (4.0, 0.0, None)
    """
    gain = validate.nonnegative("gain_db", gain_db)
    if "saturated" not in estimate.flags or "third_echo" in estimate.flags or gain <= 0:
        return None
    return max(0.0, gain - GAIN_STEP_DB)
