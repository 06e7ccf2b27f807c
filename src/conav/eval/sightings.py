"""Did the team's detector ever find a goal instance? The truth behind the detection failure classes.

``target_never_detected`` and ``target_rejected`` (``metrics.classify_failure``) differ in whether any
frame's detection of the target category lay on a true goal instance: a detection with an instance id
(the oracle and its realistic profile) names it, any other (a learned detector's mask) is matched to
the instance that holds most of its pixels in the simulator's instance image. Only eval/ sees this.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from conav.core.types import Detection, Episode, Observation

#: the team's final target counts as the goal when its centre is this close (m) to a goal object
ON_GOAL_M = 1.0


def majority_instance(instance: NDArray[np.int32], mask: NDArray[np.bool_]) -> tuple[int, int]:
    """The instance id that holds most of ``mask``'s pixels in an instance image, and how many pixels it
    holds there; ``(0, 0)`` when the mask covers no instance."""
    ids = instance[mask]
    ids = ids[ids > 0]
    if ids.size == 0:
        return 0, 0
    values, counts = np.unique(ids, return_counts=True)
    k = int(np.argmax(counts))
    return int(values[k]), int(counts[k])


class GoalSightings:
    """Counts the frames whose target detections lay on a goal instance."""

    def __init__(self, episode: Episode, instance_image: Callable[[Observation], NDArray[np.int32]]) -> None:
        self.goal_ids = {int(g.object_id) for g in episode.goals}
        self.goal_xy = [(float(g.position[0]), float(g.position[1])) for g in episode.goals]
        self.category = episode.object_category
        self.instance_image = instance_image
        self.frames = 0

    def observe(self, observations: Sequence[Observation], detections: dict[int, list[Detection]]) -> None:
        """The frames of one step and the detections the team made on them."""
        for obs in observations:
            for det in detections.get(obs.robot_id, []):
                if det.category == self.category and self._on_goal(obs, det):
                    self.frames += 1
                    break

    def _on_goal(self, obs: Observation, det: Detection) -> bool:
        if det.instance_id is not None:
            return int(det.instance_id) in self.goal_ids
        iid, _ = majority_instance(self.instance_image(obs), det.mask)
        return bool(iid) and iid in self.goal_ids

    def near_goal(self, xy: Sequence[float] | None) -> bool:
        """Is ``xy`` (a candidate's centre) on a goal object?"""
        if xy is None:
            return False
        return any(math.hypot(xy[0] - gx, xy[1] - gy) <= ON_GOAL_M for gx, gy in self.goal_xy)
