"""The simulator's frame against the survey's: the one place where z changes sign.

The world, and every simulator built on it, measures ``z`` **positive down**:
the water surface is ``z = 0``, the bed ``z = depth(x, y)``, a
:class:`~nimscore.sim.echo.Pose`'s ``z`` is the transducer's depth, and
:attr:`~nimscore.sim.world.Hit.point` is in that frame. The package's §6.1
convention (:func:`nimscore.grid.beam_points`, the grid and the survey) has
``z`` **positive up**: ``x = x_p, y = r cos(train - 90 deg), z = z_up + r
sin(train - 90 deg)`` with ``z_up`` minus the payload's depth; its scanning
plane is the world's y-z plane, a pose heading of :data:`SCAN_HEADING_DEG`.

The simulator keeps its own geometry (it is the independent oracle the survey
code is tested against) and converts at its boundary, here and only here:
:func:`convert_frame` takes points from one frame to the other, either way.

Examples
--------
>>> convert_frame([(2.0, 0.5, 1.2)])  # a bed point 1.2 m deep is at z = -1.2 in §6.1
array([[ 2. ,  0.5, -1.2]])
>>> convert_frame(convert_frame((2.0, 0.5, 1.2)))
array([2. , 0.5, 1.2])
>>> [c.tolist() for c in box_to_survey((1.0, 0.3, 0.95), (1.6, 0.75, 1.2))]  # a case 25 cm high
[[1.0, 0.3, -1.2], [1.6, 0.75, -0.95]]
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ... import validate

__all__ = ["SCAN_HEADING_DEG", "box_to_survey", "convert_frame"]

#: Pose heading (deg) that puts the head's scanning plane where §6.1 has it: the
#: y-z plane, across the transect (train 90 deg points along +y).
SCAN_HEADING_DEG = 90.0


def convert_frame(points: Any) -> np.ndarray:
    """Points ``(..., 3)`` from the world's frame (z down) to §6.1's (z up), or back.

    Both frames share ``x`` and ``y``; ``z`` changes sign, so the conversion is
    its own inverse. Returns a new float64 array of the same shape.
    """
    p = validate.array("points", points, np.float64, ndim=None).copy()
    if p.ndim == 0 or p.shape[-1] != 3:
        raise validate.InputTypeError("points", f"must have shape (..., 3), got {p.shape}")
    p[..., 2] = -p[..., 2]
    return p


def box_to_survey(lo: Any, hi: Any) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box from the world's frame to §6.1's: its (min, max) corners there.

    ``lo`` and ``hi`` are opposite corners in the world's frame (z down);
    the result's ``lo`` has the smallest x, y and z (z up) and ``hi`` the
    largest, so a box's top (its smallest world z) is ``hi[2]``. Object
    outlines and upper surfaces (:meth:`~nimscore.sim.world.objects.Box.outline`,
    :meth:`~nimscore.sim.world.objects.Cylinder.upper_surface`) go through here
    and :func:`convert_frame`.
    """
    corners = convert_frame(np.array([lo, hi], dtype=np.float64))
    return corners.min(axis=0), corners.max(axis=0)
