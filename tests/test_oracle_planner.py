"""The frontier oracle: it ranks frontiers by the true remaining distance, refuses to plan without the
episode's truth, and gets that truth only from the evaluation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conav.core.errors import InputError
from conav.eval.episode import start_episode
from conav.eval.oracle_planner import OracleFrontierPlanner
from conav.planning.registry import PLANNERS, make_planner
from test_planners import config, context, frontier, make_snapshot, open_room, robot_at
from test_truth_boundary import assets, chair_episode, small_config  # noqa: F401 - the fixture


def two_frontier_context():  # type: ignore[no-untyped-def]
    snap = make_snapshot(open_room())
    near, far = frontier(0, (50, 70)), frontier(1, (50, 10))  # 1 m and 2 m from the robot
    return context(snap, [near, far], [robot_at(0, (50, 50))]), near, far


def test_oracle_goes_where_the_target_is_not_where_the_nearest_frontier_is() -> None:
    ctx, near, far = two_frontier_context()
    far_x = far.target_xy[0]

    def truth(xy: np.ndarray) -> np.ndarray:  # the target stands 0.5 m beyond the far frontier
        return np.abs(xy[:, 0] - (far_x - 0.5)) + 0.0

    oracle = PLANNERS.get("oracle")(config("oracle", robots=1))
    assert isinstance(oracle, OracleFrontierPlanner)
    oracle.set_goal_distance(truth)
    assert oracle.assign(ctx).goals[0].frontier_id == far.id
    greedy = PLANNERS.get("greedy")(config("greedy", robots=1))
    assert greedy.assign(ctx).goals[0].frontier_id == near.id
    # with the target beyond the near frontier instead, the oracle takes that one
    oracle.set_goal_distance(lambda xy: np.abs(xy[:, 0] - (near.target_xy[0] + 0.5)))
    assert oracle.assign(ctx).goals[0].frontier_id == near.id


def test_oracle_refuses_to_plan_without_the_episodes_truth() -> None:
    ctx, _, _ = two_frontier_context()
    with pytest.raises(InputError, match="ground truth"):
        make_planner(config("oracle", robots=1)).assign(ctx)
    cfg = config("oracle", robots=1)
    cfg.planner.options["semantic_weight"] = 1.0
    with pytest.raises(InputError, match="semantic_weight"):
        make_planner(cfg)


def test_the_episode_gives_the_oracle_the_true_distance_to_the_view_points(assets) -> None:  # type: ignore[no-untyped-def]  # noqa: F811
    cfg = small_config()
    cfg.planner.name = "oracle"
    run = start_episode(assets, chair_episode(), cfg)
    planner = run.planner
    assert isinstance(planner, OracleFrontierPlanner)
    distance = planner._goal_distance
    assert distance is not None
    d = distance(np.array([[0.0, 0.0], [-2.0, 1.0], [40.0, 40.0]]))
    # the view point stands at (1, 0) in an empty room: straight-line distances, off the grid unknown
    assert d[0] == pytest.approx(1.0, abs=0.08)
    assert d[1] == pytest.approx(math.hypot(3.0, 1.0), abs=0.1)
    assert math.isinf(d[2])
    actions = run.agent.act(run.observations)
    assert len(actions) == 2
