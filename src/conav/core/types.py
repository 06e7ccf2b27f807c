"""Plain data types exchanged between the simulator, perception, mapping, planning and evaluation.

Frames and units (see DESIGN.md): metres, radians, world frame right-handed with z up; a robot pose is
(x, y, yaw) with yaw counter-clockwise from +x; the camera optical frame is x right, y down, z forward.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: HM3D ObjectNav goal categories, in the order of habitat's ``category_to_task_category_id``.
GOAL_CATEGORIES: tuple[str, ...] = ("chair", "bed", "plant", "toilet", "tv_monitor", "sofa")
#: categories of scene structure (and of geometry without semantics): never objects
STRUCTURE_CATEGORIES: frozenset[str] = frozenset({"floor", "wall", "ceiling", "door_frame", "unknown"})


class Action(IntEnum):
    """Discrete actions, numbered as habitat's ObjectNav action space."""

    STOP = 0
    MOVE_FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3
    LOOK_UP = 4
    LOOK_DOWN = 5


@dataclass(frozen=True)
class Pose:
    """Planar robot pose on the floor: position (x, y) in metres and heading yaw in radians."""

    x: float
    y: float
    yaw: float

    @property
    def xy(self) -> NDArray[np.float64]:
        return np.array([self.x, self.y], dtype=np.float64)

    def distance_to(self, other: Pose) -> float:
        return math.hypot(self.x - other.x, self.y - other.y)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics; pixel (u, v) has its centre at integer coordinates, so cx = (W - 1) / 2."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> CameraIntrinsics:
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def matrix(self) -> NDArray[np.float64]:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def vfov(self) -> float:
        """Vertical field of view in radians."""
        return 2.0 * math.atan((self.height / 2.0) / self.fy)


@dataclass
class Observation:
    """What one robot senses at one step: what a real robot has, and nothing more.

    ``depth`` is metric z-depth (float32, metres, 0 = invalid). ``pose`` is the (possibly noisy) pose
    the robot believes (its own estimate). Ground truth is not part of an observation: the simulator
    keeps the true poses and the instance-id images on its side (``MultiRobotSim.true_poses``,
    ``MultiRobotSim.instance_image``), and only eval/ wires the instance images to the oracle detector
    (:data:`InstanceSource`), so the team loop, maps and planners cannot read them.
    """

    robot_id: int
    step: int
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    pose: Pose
    camera_height: float
    camera_pitch: float
    intrinsics: CameraIntrinsics
    target_category: str
    collided: bool = False

    def ready(self) -> None:
        """Wait until ``rgb`` and ``depth`` are there. A no-op here; the simulator's observations of a step
        are rendered while the team loop works (``conav.sim.frame_chain``) and wait in this call."""


#: where a ground-truth detector (the oracle) gets the instance-id image (int32, 0 = none) of an
#: observation's frame; provided by the simulator side (see ``Observation``)
InstanceSource = Callable[[Observation], NDArray[np.int32]]


@dataclass
class Detection:
    """One detected object in an image: boolean mask, conav category name, confidence score.

    Learned detectors also give the box ``(x0, y0, x1, y1)`` in pixels and the model's raw ``label``.
    """

    mask: NDArray[np.bool_]
    category: str
    score: float
    instance_id: int | None = None
    box: tuple[float, float, float, float] | None = None
    label: str = ""


@dataclass(frozen=True)
class ViewPoint:
    """A navigable position (world, z up, on the floor) from which a goal object is visible."""

    position: tuple[float, float, float]
    yaw: float = 0.0
    iou: float = 1.0


@dataclass
class ObjectGoal:
    """One goal instance of an ObjectNav episode, with its view points (world frame, z up)."""

    object_id: int
    object_category: str
    position: tuple[float, float, float]
    view_points: list[ViewPoint]
    object_name: str = ""
    room_id: str | None = None
    room_name: str | None = None


@dataclass
class Episode:
    """An ObjectNav episode: all robots start at ``start_position``; robot 0 faces ``start_yaw``."""

    episode_id: str
    scene_id: str
    start_position: tuple[float, float, float]
    start_yaw: float
    object_category: str
    goals: list[ObjectGoal]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def view_point_xy(self) -> NDArray[np.float64]:
        """All view points of all goals as an (N, 2) array of world (x, y)."""
        pts = [vp.position[:2] for g in self.goals for vp in g.view_points]
        return np.asarray(pts, dtype=np.float64).reshape(-1, 2)
