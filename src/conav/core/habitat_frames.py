"""Conversion between habitat's y-up frame and conav's z-up world frame (done once, in loaders/writers).

habitat (x, y, z), y up, agent looking along -z  <->  conav (X, Y, Z) = (x, -z, y), z up.
A habitat yaw theta (rotation about +y) faces (-sin theta, 0, -cos theta), i.e. conav yaw theta + pi/2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from conav.core.geometry import wrap_angle

#: rows map habitat coordinates to conav coordinates: p_conav = M @ p_habitat
HABITAT_TO_WORLD: NDArray[np.float64] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def habitat_to_world(points: NDArray[np.floating] | Sequence[float]) -> NDArray[np.float64]:
    """Habitat y-up points (..., 3) to conav z-up world points."""
    p = np.asarray(points, dtype=np.float64)
    return p @ HABITAT_TO_WORLD.T


def world_to_habitat(points: NDArray[np.floating] | Sequence[float]) -> NDArray[np.float64]:
    p = np.asarray(points, dtype=np.float64)
    return p @ HABITAT_TO_WORLD


def habitat_quat_to_yaw(quat_xyzw: Sequence[float]) -> float:
    """conav yaw of a habitat rotation quaternion [x, y, z, w] (its rotation about habitat's +y)."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    # heading of the rotated habitat -z axis, projected on the floor plane
    fx = -2.0 * (x * z + w * y)
    fz = -(1.0 - 2.0 * (x * x + y * y))
    # habitat forward (fx, fz) on the x-z plane -> conav (fx, -fz)
    return wrap_angle(math.atan2(-fz, fx))


def yaw_to_habitat_quat(yaw: float) -> list[float]:
    """Habitat [x, y, z, w] quaternion (rotation about +y only) for a conav yaw."""
    theta = yaw - math.pi / 2.0
    return [0.0, math.sin(theta / 2.0), 0.0, math.cos(theta / 2.0)]
