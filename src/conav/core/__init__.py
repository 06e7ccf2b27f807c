"""Contracts shared by every part of conav: poses, observations, episodes, map frame, config, registry."""

from conav.core.errors import ConavError, InputError
from conav.core.geometry import MapGeometry, cell_to_world, world_to_cell
from conav.core.types import (
    GOAL_CATEGORIES,
    Action,
    CameraIntrinsics,
    Detection,
    Episode,
    ObjectGoal,
    Observation,
    Pose,
    ViewPoint,
)

__all__ = [
    "GOAL_CATEGORIES",
    "Action",
    "CameraIntrinsics",
    "ConavError",
    "Detection",
    "Episode",
    "InputError",
    "MapGeometry",
    "ObjectGoal",
    "Observation",
    "Pose",
    "ViewPoint",
    "cell_to_world",
    "world_to_cell",
]
