"""Classical global planners: frontier-to-robot assignment without a VLM (the paper's baselines and more).

Registered names (``PlannerConfig.name``):

- ``greedy``: repeatedly the globally closest (robot, frontier) pair among the robots and frontiers not
  assigned yet, by geodesic distance. Equivalently, each robot in turn (the one with the smallest distance
  to any free frontier first) takes its nearest unassigned frontier.
- ``cost_utility``: score ``S = U - lambda * C`` with ``C`` the geodesic distance (m) and ``U`` the
  frontier's length in metres (``size * resolution``), ``lambda = PlannerConfig.cu_lambda``; assigned with
  the same greedy de-confliction on the scores. ``options["cu_utility"] = "normalised"`` uses
  ``U = size / max size`` and ``C = distance / max finite distance`` instead (both in [0, 1]).
- ``hungarian``: the joint assignment maximising the summed cost-utility scores
  (``scipy.optimize.linear_sum_assignment``).
- ``nearest``: each robot takes its nearest frontier, with no coordination (robots may share one), as
  the authors' ROS code does.

The paper's "random sample on map" baselines (``random``, ``random_explored``) live in
``planning.random_sampling``.

Distance fields are marched on a grid ``options["field_scale"]`` (default 2) times coarser than the map:
four times faster, and distances good to about 10 cm, plenty to rank frontiers.

A robot's previous frontier (the current frontier nearest its last goal, within 0.75 m) costs
``options["keep_bonus"]`` metres less (default 1.0), so that goals do not flip back and forth as the
frontiers change a little with every step; a robot is never re-sent to a frontier it already stands
at (within ``goal_radius``) or to the one it got stuck on, while it has another.

Fallbacks (reported in ``Assignment.info["fallback"]``, per robot in ``info["robot_fallback"]``):

- "squeezed": a robot that reaches no frontier on the planning map (boxed in by inflated obstacles,
  e.g. in a cramped start or after collision marks) is planned for again with obstacles inflated less
  (``geodesic.squeeze_ladder``: one cell below the robot radius, then one cell), as the local policy
  squeezes through the same way;
- "shared_frontier": with fewer reachable frontiers than robots, the robots left over share their best
  frontier (a frontier is still the only place where something new can be seen);
- "no_frontiers" / "no_reachable_frontier": a goal sampled (``kind="sample"``) in reachable explored
  free space, away from the other robots and their goals, and beyond the local goal radius.

Unreachable frontiers (infinite geodesic distance) are never chosen.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from conav.core.config import TeamConfig
from conav.core.errors import InputError
from conav.core.interfaces import (
    Assignment,
    Frontier,
    GlobalPlanner,
    Goal,
    PlanningContext,
)
from conav.planning.geodesic import (
    DistanceField,
    FieldCache,
    crop_box,
    inflate,
    open_around,
    radius_cells,
    squeeze_ladder,
)
from conav.planning.goal_sampling import (
    SAMPLE_MIN_SEPARATION,
    SAMPLE_MIN_TRAVEL,
    fallback_summary,
    field_scale,
    sample_explored,
)
from conav.planning.random_sampling import RandomPlanner
from conav.planning.registry import PLANNERS

#: the planner options every frontier planner reads
FRONTIER_OPTIONS = frozenset({"keep_bonus", "field_scale"})
#: and those that cost-utility planning reads (``cu_utility`` for cost-utility and the planners on it)
COST_UTILITY_OPTIONS = FRONTIER_OPTIONS | {"cu_utility"}
#: a stuck robot is not sent back to a frontier within this distance (m) of the goal it was stuck on
STUCK_AVOID_RADIUS = 0.5
#: fallback goals are drawn at least this far (m) beyond the local policy's goal radius
SAMPLE_MARGIN = 0.2
#: a frontier whose target lies this close (m) to a robot's previous goal counts as that same goal
KEEP_RADIUS = 0.75


def check_options(config: TeamConfig, allowed: frozenset[str], planner: str) -> None:
    """An error naming every ``planner.options`` key the planner does not read, and those it does."""
    unknown = sorted(set(config.planner.options) - allowed)
    if unknown:
        raise InputError(
            f"planner.options: {', '.join(unknown)} not an option of the {planner} planner "
            f"(options: {', '.join(sorted(allowed))})"
        )


# --------------------------------------------------------------------------- assignment
def greedy_pairs(work: NDArray[np.float64], penalty: NDArray[np.float64] | None = None) -> list[int | None]:
    """Repeatedly the best remaining (row, column) pair of ``work`` (changed in place; ``-inf`` is
    infeasible; ties: lowest row, then column). With ``penalty`` (columns x columns), taking column
    ``c`` lowers every column ``j`` by ``penalty[c, j]`` for the rows still to assign."""
    rows, cols = work.shape
    out: list[int | None] = [None] * rows
    for _ in range(min(rows, cols)):
        flat = int(np.argmax(work))
        r, c = divmod(flat, cols)
        if not np.isfinite(work[r, c]):
            break
        out[r] = c
        work[r, :] = -np.inf
        work[:, c] = -np.inf
        if penalty is not None:
            work -= penalty[c][None, :]
    return out


def assign_by_scores(scores: NDArray[np.float64], method: str = "greedy") -> list[int | None]:
    """Distinct columns (frontiers) for the rows (robots) of a score matrix; higher is better.

    ``-inf`` (or NaN) marks an infeasible pair, never chosen. ``method``:
    ``"greedy"``: repeatedly take the best remaining (row, column) pair (ties: lowest row, then column);
    ``"optimal"``: the assignment with the most feasible pairs and, among those, the largest total score.
    Rows left without a column (fewer feasible columns than rows) get ``None``.
    """
    s = np.where(np.isnan(scores), -np.inf, np.asarray(scores, dtype=np.float64))
    if s.ndim != 2:
        raise ValueError("scores must be a (robots, frontiers) matrix")
    rows, cols = s.shape
    out: list[int | None] = [None] * rows
    if rows == 0 or cols == 0:
        return out
    feasible = np.isfinite(s)
    if method == "greedy":
        return greedy_pairs(s.copy())
    if method == "optimal":
        if not feasible.any():
            return out
        finite = s[feasible]
        spread = float(finite.max() - finite.min()) + 1.0
        # an infeasible pair costs more than any difference in feasible totals: most feasible pairs first
        penalty = float(finite.min()) - spread * (min(rows, cols) + 1)
        rr, cc = linear_sum_assignment(np.where(feasible, s, penalty), maximize=True)
        for r, c in zip(rr, cc, strict=True):
            if feasible[r, c]:
                out[int(r)] = int(c)
        return out
    raise ValueError(f"unknown assignment method {method!r}")


# --------------------------------------------------------------------------- geodesic costs
def robot_fields(
    ctx: PlanningContext,
    cache: FieldCache,
    open_radius: int,
    include: Sequence[tuple[int, int]] = (),
    scale: int = 1,
) -> list[DistanceField]:
    """One geodesic distance field per robot, from its cell, over ``ctx.traversible``."""
    snap = ctx.map
    geo = snap.geometry
    fields = []
    for robot in ctx.robots:
        cell = geo.pose_cell(robot.pose)
        trav = open_around(ctx.traversible, snap.obstacle, cell, open_radius)
        box = crop_box(geo.shape, snap.known_bbox, include=[cell, *include])
        fields.append(cache.get(trav, cell, geo.resolution, box, scale=scale))
    return fields


def frontier_costs(
    fields: Sequence[DistanceField], frontiers: Sequence[Frontier], window: int
) -> NDArray[np.float64]:
    """(robots, frontiers) geodesic distances (m) to each frontier's target cell, ``inf`` if unreachable.

    A target cell may lie in an inflated obstacle margin: the cost is the smallest geodesic distance to a
    reachable cell within ``window`` cells of it plus that cell's straight-line offset from the target
    (for a reachable target this is its own distance, up to the FMM's discretisation).
    """
    out = np.full((len(fields), len(frontiers)), np.inf)
    if not frontiers:
        return out
    targets = np.array([f.target_cell for f in frontiers], dtype=np.int64)
    d = np.arange(-window, window + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    rows = targets[:, 0, None] + dr.ravel()[None, :]
    cols = targets[:, 1, None] + dc.ravel()[None, :]
    offset = np.hypot(dr, dc).ravel()[None, :]
    for i, field in enumerate(fields):
        out[i] = (field.at(rows, cols) + offset * field.resolution).min(axis=1)
    return out


# --------------------------------------------------------------------------- planners
class FrontierPlanner(GlobalPlanner):
    """Scores every (robot, frontier) pair and assigns distinct frontiers (subclasses define the scores)."""

    name = "frontier"
    #: "greedy", "optimal" or "independent" (no de-confliction)
    method = "greedy"

    def __init__(self, config: TeamConfig) -> None:
        self.config = config
        res = config.map.resolution
        self.open_radius = radius_cells(config.local.inflation_radius, res)
        self.window = self.open_radius + 1
        self.cache = FieldCache(capacity=max(4, 2 * config.robots))
        self.scale = field_scale(config)
        bonus = config.planner.options.get("keep_bonus", 1.0)
        if isinstance(bonus, bool) or not isinstance(bonus, (int, float)) or bonus < 0:
            raise InputError(f"planner.options.keep_bonus: expected metres >= 0, got {bonus!r}")
        self.keep_bonus = float(bonus)

    def reset(self, num_robots: int, rng: np.random.Generator) -> None:
        self.cache.clear()

    def scores(self, costs: NDArray[np.float64], ctx: PlanningContext) -> NDArray[np.float64]:
        """Higher is better; ``-inf`` where the frontier is unreachable."""
        return -costs

    def choose(
        self, scores: NDArray[np.float64], frontiers: Sequence[Frontier], ctx: PlanningContext
    ) -> list[int | None]:
        """A frontier index (or None) per robot from the score matrix, by ``method``."""
        if self.method == "independent":
            return [int(np.argmax(row)) if np.isfinite(row).any() else None for row in scores]
        return assign_by_scores(scores, self.method)

    def _squeezed_fields(self, ctx: PlanningContext, i: int) -> list[DistanceField]:
        """Robot ``i``'s fields with obstacles inflated less than normal (``squeeze_ladder``)."""
        snap = ctx.map
        geo = snap.geometry
        cell = geo.pose_cell(ctx.robots[i].pose)
        box = crop_box(geo.shape, snap.known_bbox, include=[cell, *(f.target_cell for f in ctx.frontiers)])
        out = []
        local = self.config.local
        for squeeze in squeeze_ladder(self.config.robot.radius, local.inflation_radius, geo.resolution):
            trav = open_around(~inflate(snap.obstacle, squeeze), snap.obstacle, cell, self.open_radius)
            out.append(self.cache.get(trav, cell, geo.resolution, box, scale=self.scale))
        return out

    def _squeeze(
        self,
        ctx: PlanningContext,
        fields: list[DistanceField],
        costs: NDArray[np.float64],
        frontiers: Sequence[Frontier],
        targets: Sequence[tuple[int, int]],
    ) -> list[int]:
        """Robots that reach no frontier try again on a tighter inflation (in place); returns them."""
        out = []
        for i in range(len(fields)):
            if not frontiers or np.isfinite(costs[i]).any():
                continue
            for field in self._squeezed_fields(ctx, i):
                row = frontier_costs([field], frontiers, self.window)[0]
                if np.isfinite(row).any():
                    costs[i] = row
                    fields[i] = field
                    out.append(i)
                    break
        return out

    def assign(self, ctx: PlanningContext) -> Assignment:
        frontiers = list(ctx.frontiers)
        targets = [f.target_cell for f in frontiers]
        fields = robot_fields(ctx, self.cache, self.open_radius, targets, self.scale)
        costs = frontier_costs(fields, frontiers, self.window)
        squeezed = self._squeeze(ctx, fields, costs, frontiers, targets)
        scores = self.scores(_keep_bonus(costs, frontiers, ctx, self.keep_bonus), ctx)
        scores = np.where(np.isfinite(costs), scores, -np.inf)
        scores = _avoid_stuck_goals(scores, frontiers, ctx, self.config.local.goal_radius)
        chosen = self.choose(scores, frontiers, ctx)
        reasons: dict[int, str] = {i: "squeezed" for i in squeezed}
        for i, c in enumerate(chosen):
            if c is None and np.isfinite(scores[i]).any():
                chosen[i] = int(np.argmax(scores[i]))
                reasons[i] = "shared_frontier"
        goals: list[Goal | None] = [None] * len(ctx.robots)
        for i, c in enumerate(chosen):
            if c is not None:
                f = frontiers[c]
                goals[i] = Goal(f.target_xy, kind="frontier", frontier_id=f.id)
        for i, goal in enumerate(goals):
            if goal is None:
                away = [(r.pose.x, r.pose.y) for j, r in enumerate(ctx.robots) if j != i]
                away += [g.xy for g in goals if g is not None]
                min_travel = self.config.local.goal_radius + SAMPLE_MARGIN
                goal = sample_explored(ctx.map, fields[i], ctx.rng, away, min_travel)
                for field in self._squeezed_fields(ctx, i) if goal.kind == "hold" else []:
                    # boxed in on the map: sample where the robot could squeeze through
                    goal = sample_explored(ctx.map, field, ctx.rng, away, min_travel)
                    if goal.kind != "hold":
                        reasons[i] = "squeezed"
                        break
                goals[i] = goal
                reasons.setdefault(i, "no_frontiers" if not frontiers else "no_reachable_frontier")
        final = [g for g in goals if g is not None]
        info: dict[str, object] = {
            "planner": self.name,
            "frontier_ids": [None if c is None else frontiers[c].id for c in chosen],
            "costs_m": [[_round(v) for v in row] for row in costs],
        }
        if reasons:
            info["fallback"] = fallback_summary(reasons)
            info["robot_fallback"] = {f"robot_{i}": r for i, r in sorted(reasons.items())}
        return Assignment(final, info)


def _round(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 3)


def _keep_bonus(
    costs: NDArray[np.float64], frontiers: Sequence[Frontier], ctx: PlanningContext, bonus: float
) -> NDArray[np.float64]:
    """Costs with ``bonus`` metres taken off each robot's previous frontier (if it is still there), so
    that robots do not swap goals back and forth as the frontiers change shape a little every step."""
    out = costs.copy()
    prev = ctx.previous
    if bonus <= 0 or prev is None or not frontiers or "start" in ctx.events:
        return out
    t = np.array([f.target_xy for f in frontiers])
    for i in range(min(len(prev.goals), len(ctx.robots))):
        goal = prev.goals[i]
        if goal.kind != "frontier":
            continue
        d = np.hypot(t[:, 0] - goal.xy[0], t[:, 1] - goal.xy[1])
        j = int(np.argmin(d))
        if d[j] <= KEEP_RADIUS and np.isfinite(out[i, j]):
            out[i, j] = max(0.0, out[i, j] - bonus)
    return out


def _avoid_stuck_goals(
    scores: NDArray[np.float64], frontiers: Sequence[Frontier], ctx: PlanningContext, reached_radius: float
) -> NDArray[np.float64]:
    """Frontiers a robot should not get again, if it has another option: one it already stands at (it
    would report "reached" at once), and the one it was stuck on."""
    out = scores.copy()
    if not frontiers:
        return out
    t = np.array([f.target_xy for f in frontiers])
    for i, robot in enumerate(ctx.robots):
        bad = np.hypot(t[:, 0] - robot.pose.x, t[:, 1] - robot.pose.y) <= reached_radius
        goal = robot.goal
        if robot.stuck and goal is not None and goal.kind == "frontier":
            bad |= np.hypot(t[:, 0] - goal.xy[0], t[:, 1] - goal.xy[1]) < STUCK_AVOID_RADIUS
        if bad.any() and (np.isfinite(out[i]) & ~bad).any():
            out[i, bad] = -np.inf
    return out


class GreedyPlanner(FrontierPlanner):
    name = "greedy"
    method = "greedy"


class NearestPlanner(FrontierPlanner):
    name = "nearest"
    method = "independent"


class CostUtilityPlanner(FrontierPlanner):
    name = "cost_utility"
    method = "greedy"

    def __init__(self, config: TeamConfig) -> None:
        super().__init__(config)
        self.lam = float(config.planner.cu_lambda)
        self.utility = str(config.planner.options.get("cu_utility", "length"))
        if self.utility not in ("length", "normalised"):
            raise InputError(
                f"planner.options.cu_utility: expected 'length' or 'normalised', got {self.utility!r}"
            )

    def scores(self, costs: NDArray[np.float64], ctx: PlanningContext) -> NDArray[np.float64]:
        sizes = np.array([f.size for f in ctx.frontiers], dtype=np.float64)
        if self.utility == "length":
            utility = sizes * ctx.map.geometry.resolution
            cost = costs
        else:
            utility = sizes / max(1.0, float(sizes.max(initial=0.0)))
            finite = costs[np.isfinite(costs)]
            cost = costs / max(1e-9, float(finite.max(initial=0.0)))
        return utility[None, :] - self.lam * cost


class HungarianPlanner(CostUtilityPlanner):
    name = "hungarian"
    method = "optimal"


@PLANNERS.register("greedy")
def _greedy(config: TeamConfig) -> GlobalPlanner:
    return GreedyPlanner(config)


@PLANNERS.register("nearest")
def _nearest(config: TeamConfig) -> GlobalPlanner:
    return NearestPlanner(config)


@PLANNERS.register("cost_utility")
def _cost_utility(config: TeamConfig) -> GlobalPlanner:
    return CostUtilityPlanner(config)


@PLANNERS.register("hungarian")
def _hungarian(config: TeamConfig) -> GlobalPlanner:
    return HungarianPlanner(config)


__all__ = [
    "CostUtilityPlanner",
    "FrontierPlanner",
    "GreedyPlanner",
    "HungarianPlanner",
    "NearestPlanner",
    "RandomPlanner",
    "SAMPLE_MIN_SEPARATION",
    "SAMPLE_MIN_TRAVEL",
    "assign_by_scores",
    "check_options",
    "fallback_summary",
    "field_scale",
    "frontier_costs",
    "robot_fields",
    "sample_explored",
]
