"""The simulated robot's motion: trapezoidal velocity profiles and cable slip.

Used by :class:`~nimscore.sim.nims.SimulatedNims`: each axis moves from rest to
rest on a trapezoidal profile (triangular when the move is too short to reach
its velocity), and :class:`CableSlip` describes slips of the horizontal cable on
its drive as a Poisson process along the distance travelled.

Examples
--------
>>> round(trapezoid_duration(10.0, 1.0, 0.5), 3)  # 2 s up, 6 s cruise, 2 s down
12.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..validate import finite, in_range, nonnegative, positive

__all__ = ["CableSlip", "SlipEvent", "trapezoid_duration"]


@dataclass(frozen=True)
class CableSlip:
    """Slip of the horizontal cable on its drive.

    Parameters
    ----------
    probability_per_m : float
        Probability of at least one slip per metre travelled on x, in ``[0, 1)``.
    max_slip_m : float
        Largest single slip, metres (sizes are uniform in ``[0, max_slip_m]``).
    """

    probability_per_m: float = 0.02
    max_slip_m: float = 0.3

    def __post_init__(self) -> None:
        in_range("probability_per_m", self.probability_per_m, 0.0, 1.0, open_hi=True)
        nonnegative("max_slip_m", self.max_slip_m)

    @property
    def rate_per_m(self) -> float:
        """Rate of the Poisson process of slips, events per metre."""
        return -math.log1p(-float(self.probability_per_m))


@dataclass(frozen=True)
class SlipEvent:
    """One cable slip.

    Attributes
    ----------
    travel_m : float
        Total distance travelled on x (by the encoder) when it happened.
    x_m : float
        Reported (encoder) x at that moment.
    slip_m : float
        Change of the error ``true x - reported x``, signed (against the travel).
    """

    travel_m: float
    x_m: float
    slip_m: float


def trapezoid_duration(distance: float, velocity: float, acceleration: float) -> float:
    """Time of a rest-to-rest move on a trapezoidal velocity profile.

    Parameters
    ----------
    distance : float
        Length of the move, metres (the sign is ignored).
    velocity : float
        Cruise velocity, m/s, > 0.
    acceleration : float
        Acceleration and deceleration, m/s², > 0.

    Returns
    -------
    float
        ``d/v + v/a`` when the move reaches ``v`` (``d >= v²/a``), else the
        triangular ``2 sqrt(d/a)``; seconds.

    Examples
    --------
    >>> trapezoid_duration(30.0, 0.5, 0.25)
    62.0
    >>> trapezoid_duration(1.0, 0.5, 0.25)
    4.0
    """
    d = abs(finite("distance", distance))
    v = positive("velocity", velocity)
    a = positive("acceleration", acceleration)
    if d >= v * v / a:
        return d / v + v / a
    return 2.0 * math.sqrt(d / a)


@dataclass(frozen=True)
class Segment:
    """Constant acceleration from ``(t0, p0, v0)`` for ``duration`` seconds."""

    t0: float
    duration: float
    p0: float
    v0: float
    acc: float

    def state(self, t: float) -> tuple[float, float]:
        dt = min(max(t - self.t0, 0.0), self.duration)
        return self.p0 + self.v0 * dt + 0.5 * self.acc * dt * dt, self.v0 + self.acc * dt

    @property
    def end(self) -> tuple[float, float, float]:
        """Time, position and velocity at the end (computed from ``duration`` alone, so
        that positions do not depend on the wall-clock instant the plan was made)."""
        d = self.duration
        p = self.p0 + self.v0 * d + 0.5 * self.acc * d * d
        return self.t0 + d, p, self.v0 + self.acc * d


class AxisPlan:
    """The motion of one axis to its target: constant-acceleration segments.

    The velocity never changes sign inside a segment, so path length within a
    segment is ``|p(t) - p0|``.
    """

    def __init__(
        self, t: float, p: float, v: float, target: float, v_max: float, acc: float
    ) -> None:
        self.target = target
        segments: list[Segment] = []
        if v != 0.0:  # brake to a stop first
            dur = abs(v) / acc
            segments.append(Segment(t, dur, p, v, -math.copysign(acc, v)))
            t, p, _ = segments[-1].end
        dist = abs(target - p)
        if dist > 0.0:
            s = math.copysign(1.0, target - p)
            t_acc = v_max / acc
            if dist >= v_max * v_max / acc:
                vp, t_cruise = v_max, (dist - v_max * v_max / acc) / v_max
            else:
                vp, t_cruise = math.sqrt(dist * acc), 0.0
                t_acc = vp / acc
            segments.append(Segment(t, t_acc, p, 0.0, s * acc))
            t, p, _ = segments[-1].end
            if t_cruise > 0.0:
                segments.append(Segment(t, t_cruise, p, s * vp, 0.0))
                t, p, _ = segments[-1].end
            segments.append(Segment(t, t_acc, p, s * vp, -s * acc))
            t, _, _ = segments[-1].end
        self.segments = segments
        self.t_end = t
        self._starts: list[float] = []  # path length at each segment's start
        self._signs: list[float] = []
        total = 0.0
        for seg in segments:
            _, p_end, _ = seg.end
            self._starts.append(total)
            self._signs.append(1.0 if p_end >= seg.p0 else -1.0)
            total += abs(p_end - seg.p0)
        self.length = total

    def state(self, t: float) -> tuple[float, float]:
        """Position and velocity at time ``t`` (the target, at rest, after the end)."""
        if t >= self.t_end or not self.segments:
            return self.target, 0.0
        for seg in self.segments:
            if t < seg.t0 + seg.duration:
                return seg.state(t)
        return self.target, 0.0  # pragma: no cover - t < t_end falls in a segment

    def path_length(self, t: float) -> float:
        """Distance travelled from the start of the plan to time ``t``."""
        if t >= self.t_end:
            return self.length
        for seg, start in zip(self.segments, self._starts, strict=True):
            if t < seg.t0 + seg.duration:
                return start + abs(seg.state(t)[0] - seg.p0)
        return self.length  # pragma: no cover

    def at_length(self, s: float) -> tuple[float, float]:
        """Position and direction of travel where path length ``s`` is reached."""
        for seg, start, sign in zip(self.segments, self._starts, self._signs, strict=True):
            _, p_end, _ = seg.end
            if s <= start + abs(p_end - seg.p0):
                return seg.p0 + sign * (s - start), sign
        sign = self._signs[-1] if self._signs else 1.0
        return self.target, sign
