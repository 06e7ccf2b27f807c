"""The frontier oracle: an upper bound on what choosing frontiers well can buy, for evaluation only.

Registered as ``oracle``. It plans like greedy (same geodesic costs on the team's map, same
de-confliction, keep bonus and fallbacks) but scores robot r for frontier f by the *true* remaining
distance ``-(C(r, f) + D(f))``, with ``D(f)`` the geodesic distance (on the scene's navigability grid)
from the frontier's target to the nearest goal view point of the episode. A planner that only sees the
team's map can at best approach it: its gain over greedy is the headroom that frontier choice has on a
benchmark, everything else (local planning, when the target is recognised, stopping) being equal.

It reads the episode's truth, so it lives in ``eval`` and gets that truth from ``start_episode``
(``set_goal_distance``); built anywhere else it refuses to plan.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from conav.core.config import TeamConfig
from conav.core.errors import InputError
from conav.core.interfaces import GlobalPlanner, PlanningContext
from conav.planning.classical import FRONTIER_OPTIONS, FrontierPlanner, check_options
from conav.planning.registry import PLANNERS

if TYPE_CHECKING:  # the registry imports this module wherever planners load: no simulator import then
    from conav.sim.navigability import NavGrid

#: world (N, 2) points -> true geodesic metres to the nearest goal view point (inf where unknown)
GoalDistance = Callable[[NDArray[np.float64]], NDArray[np.float64]]
#: a frontier whose true distance is unknown (its target off the navigability grid) counts as this
#: many metres farther than the farthest known one
UNKNOWN_EXTRA_M = 5.0


def goal_distance_from(navgrid: NavGrid, view_points_xy: NDArray[np.float64]) -> GoalDistance:
    """True geodesic distance to the nearest of ``view_points_xy``, snapped onto the grid within 0.5 m."""
    field = navgrid.distance_field(view_points_xy)

    def distance(xy: NDArray[np.float64]) -> NDArray[np.float64]:
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.array([navgrid.snapped_field_value(field, float(x), float(y)) for x, y in pts])

    return distance


class OracleFrontierPlanner(FrontierPlanner):
    name = "oracle"
    method = "greedy"

    def __init__(self, config: TeamConfig) -> None:
        super().__init__(config)
        check_options(config, FRONTIER_OPTIONS, "oracle")
        self._goal_distance: GoalDistance | None = None

    def set_goal_distance(self, distance: GoalDistance) -> None:
        """The episode's truth, from the evaluation (``eval.episode.start_episode``)."""
        self._goal_distance = distance

    def scores(self, costs: NDArray[np.float64], ctx: PlanningContext) -> NDArray[np.float64]:
        if self._goal_distance is None:
            raise InputError(
                "planner 'oracle' reads the episode's ground truth and runs only inside an evaluation "
                "(conav eval / conav run on the embedded simulator)"
            )
        targets = np.array([f.target_xy for f in ctx.frontiers], dtype=np.float64).reshape(-1, 2)
        remaining = self._goal_distance(targets)
        known = np.isfinite(remaining)
        worst = float(remaining[known].max()) if known.any() else 0.0
        remaining = np.where(known, remaining, worst + UNKNOWN_EXTRA_M)
        return -(costs + remaining[None, :])


@PLANNERS.register("oracle")
def make_oracle_planner(config: TeamConfig) -> GlobalPlanner:
    return OracleFrontierPlanner(config)
