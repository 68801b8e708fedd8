"""The payload-depth rule: where the profiler lowers the head over a bed.

The rule lives here, below the survey layer, in one place: the depth profiler
(:class:`~nimscore.survey.depth.DepthProfiler`) lowers the head by it and the
survey plan (:mod:`nimscore.survey.plan`) takes its defaults from it.

It is a safety rule, not a fit: its three constants were set by hand when the
profiler was written (the head just below the surface where the water is too
shallow for an up range, both ranges clear of the transmit ring-down, a
deepest payload depth), not fitted to recorded data or to a simulator's
output. The simulated lake and pool were the only bench they ran on when they
were chosen; :data:`CLEARANCE_M` and the 0.3 m margin of the shallow-water
test in particular are still to be checked against a real head's ring-down.

Examples
--------
>>> payload_depth_m(0.8)  # too shallow for an up range: just below the surface
0.1
>>> payload_depth_m(4.0)
2.0
>>> payload_depth_m(10.0)  # never deeper than the deepest the payload goes
3.0
"""

from __future__ import annotations

__all__ = ["CLEARANCE_M", "MAX_PAYLOAD_Z_M", "SHALLOW_Z_M", "payload_depth_m"]

#: Payload depth (m) where the water is too shallow for an up range.
SHALLOW_Z_M = 0.1
#: Least range (m) either way that is clear of the ring-down blanking.
CLEARANCE_M = 0.4
#: Deepest (m) the payload goes.
MAX_PAYLOAD_Z_M = 3.0


def payload_depth_m(
    expected_m: float,
    *,
    shallow_z_m: float = SHALLOW_Z_M,
    clearance_m: float = CLEARANCE_M,
    max_payload_z_m: float = MAX_PAYLOAD_Z_M,
) -> float:
    """Head depth over an ``expected_m`` deep bed: half the depth, within limits.

    Where the water is shallower than ``2 * clearance_m + 0.3`` m (no room for
    both an up and a down range clear of the ring-down) the head stays at
    ``shallow_z_m``; elsewhere it goes to half the depth, at least
    ``clearance_m`` and at most ``max_payload_z_m``.
    """
    if expected_m < 2 * clearance_m + 0.3:
        return shallow_z_m
    return min(max(expected_m / 2, clearance_m), max_payload_z_m)
