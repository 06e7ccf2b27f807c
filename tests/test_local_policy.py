"""FMM local policy driving a simulated point robot (0.25 m steps, 30° turns, grid collisions)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from conav.core.config import LocalPolicyConfig, RobotConfig
from conav.core.geometry import MapGeometry
from conav.core.interfaces import Goal, MapSnapshot
from conav.core.types import Action, Pose
from conav.planning.geodesic import inflate, radius_cells
from conav.planning.local import FmmLocalPolicy, LocalDecision

RES = 0.05


@dataclass
class PointRobot:
    """Grid world: ``world`` obstacles block the robot's disk; the map shows what was seen (``reveal`` m)."""

    world: np.ndarray
    pose: Pose
    pitch: float = 0.0
    reveal: float | None = None
    blocked: bool = False  # refuse every forward step (as if pushing against something unmapped)
    hidden: np.ndarray | None = None  # obstacles the map never shows (glass, thin legs...)
    robot: RobotConfig = field(default_factory=RobotConfig)
    collided: bool = False
    trail: list[Pose] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.geo = MapGeometry(0.0, 0.0, RES, *self.world.shape)
        self.seen = np.zeros_like(self.world) if self.reveal is not None else np.ones_like(self.world)
        solid = self.world if self.hidden is None else self.world | self.hidden
        self.solid = inflate(solid, radius_cells(self.robot.radius, RES) - 1)
        self._look()

    def _look(self) -> None:
        if self.reveal is None:
            return
        rows, cols = np.indices(self.world.shape)
        x, y = (cols + 0.5) * RES, (rows + 0.5) * RES
        self.seen |= (x - self.pose.x) ** 2 + (y - self.pose.y) ** 2 <= self.reveal**2

    def snapshot(self) -> MapSnapshot:
        explored = self.seen.copy()
        obstacle = self.world & explored
        rr, cc = np.nonzero(explored)
        return MapSnapshot(
            geometry=self.geo,
            obstacle=obstacle,
            explored=explored,
            floor=explored & ~obstacle,
            topview=np.zeros((*self.world.shape, 3), np.uint8),
            category=np.full(self.world.shape, -1, np.int16),
            categories=(),
            known_bbox=(int(rr.min()), int(rr.max()) + 1, int(cc.min()), int(cc.max()) + 1),
        )

    def step(self, action: Action) -> None:
        self.collided = False
        p = self.pose
        if action == Action.MOVE_FORWARD:
            ts = np.linspace(0.0, self.robot.forward_step, 6)[1:]
            xs, ys = p.x + ts * math.cos(p.yaw), p.y + ts * math.sin(p.yaw)
            r, c = self.geo.world_to_cell(xs, ys)
            inside = self.geo.inside(r, c)
            hit = self.blocked or not inside.all() or self.solid[r, c].any()
            if hit:
                self.collided = True
            else:
                self.pose = Pose(float(xs[-1]), float(ys[-1]), p.yaw)
        elif action == Action.TURN_LEFT:
            self.pose = Pose(p.x, p.y, p.yaw + self.robot.turn)
        elif action == Action.TURN_RIGHT:
            self.pose = Pose(p.x, p.y, p.yaw - self.robot.turn)
        elif action == Action.LOOK_DOWN:
            self.pitch -= self.robot.tilt
        elif action == Action.LOOK_UP:
            self.pitch += self.robot.tilt
        self.trail.append(self.pose)
        self._look()


def drive(
    sim: PointRobot,
    goal: Goal,
    steps: int,
    stop_at_goal: bool = False,
    policy: FmmLocalPolicy | None = None,
) -> list[LocalDecision]:
    policy = policy or FmmLocalPolicy(LocalPolicyConfig(), sim.robot)
    out = []
    for _ in range(steps):
        d = policy.act(sim.pose, sim.pitch, goal, sim.snapshot(), sim.collided, stop_at_goal)
        out.append(d)
        if d.action == Action.STOP or d.reached:
            break
        sim.step(d.action)
    return out


def wall_with_gap() -> np.ndarray:
    """6 m x 6 m room; a wall across y = 3 m with a 1 m gap at x in [4.5, 5.5]."""
    world = np.zeros((120, 120), bool)
    world[0, :] = world[-1, :] = world[:, 0] = world[:, -1] = True
    world[59:61, :90] = True
    world[59:61, 110:] = True
    return world


def test_reaches_frontier_goal_through_the_gap() -> None:
    sim = PointRobot(wall_with_gap(), Pose(1.0, 1.0, math.pi / 2), pitch=math.radians(-30))
    goal = Goal((1.0, 5.0), kind="frontier")
    decisions = drive(sim, goal, 200)
    assert decisions[-1].reached
    assert math.hypot(sim.pose.x - 1.0, sim.pose.y - 5.0) <= LocalPolicyConfig().goal_radius
    assert not any(d.action == Action.STOP for d in decisions)
    pairs = zip(sim.trail, sim.trail[1:], strict=False)
    crossings = [(a, b) for a, b in pairs if (a.y - 3.0) * (b.y - 3.0) <= 0]
    assert crossings and all(4.5 < a.x < 5.5 and 4.5 < b.x < 5.5 for a, b in crossings)
    assert sum(1 for d in decisions if d.action == Action.MOVE_FORWARD) < 60


def test_reaches_goal_on_a_map_revealed_while_driving() -> None:
    # the wall is unknown at first (optimistic planning straight at it), then seen and avoided
    sim = PointRobot(wall_with_gap(), Pose(1.0, 1.0, math.pi / 2), pitch=math.radians(-30), reveal=1.5)
    policy = FmmLocalPolicy(LocalPolicyConfig(), sim.robot)
    decisions = drive(sim, Goal((1.0, 5.0), kind="sample"), 300, policy=policy)
    assert decisions[-1].reached
    assert policy.counters["replans"] >= 2
    assert any(d.info.get("replanned") for d in decisions[5:])


def test_fields_are_reused_between_replans() -> None:
    sim = PointRobot(wall_with_gap(), Pose(1.0, 1.0, 0.0), pitch=math.radians(-30))
    policy = FmmLocalPolicy(LocalPolicyConfig(replan_every=5), sim.robot)
    decisions = drive(sim, Goal((5.0, 1.5), kind="frontier"), 100, policy=policy)
    assert decisions[-1].reached
    assert policy.counters["replans"] <= len(decisions) // 5 + 2


def test_stop_only_for_target_goals_within_stop_radius() -> None:
    cfg = LocalPolicyConfig()
    rng = np.random.default_rng(0)
    for _ in range(4):
        start = Pose(float(rng.uniform(0.8, 2.0)), float(rng.uniform(3.5, 5.0)), float(rng.uniform(-3, 3)))
        goal_xy = (float(rng.uniform(3.0, 5.0)), float(rng.uniform(3.8, 5.0)))
        sim = PointRobot(wall_with_gap(), start, pitch=math.radians(-30))
        decisions = drive(sim, Goal(goal_xy, kind="target"), 200, stop_at_goal=True)
        assert decisions[-1].action == Action.STOP
        assert math.hypot(sim.pose.x - goal_xy[0], sim.pose.y - goal_xy[1]) <= cfg.stop_radius
        assert sum(d.action == Action.STOP for d in decisions) == 1
    # the same point as a frontier goal, or a target without stop_at_goal: never STOP
    for kind, stop in (("frontier", True), ("target", False)):
        sim = PointRobot(wall_with_gap(), Pose(1.0, 4.0, 0.0), pitch=math.radians(-30))
        decisions = drive(sim, Goal((3.03, 4.41), kind=kind), 120, stop_at_goal=stop)
        assert not any(d.action == Action.STOP for d in decisions)


def test_target_behind_wall_is_reached_through_gap_then_stop() -> None:
    sim = PointRobot(wall_with_gap(), Pose(2.0, 2.5, math.pi / 2), pitch=math.radians(-30))
    goal_xy = (2.02, 3.57)  # 1 m straight ahead, across the wall
    decisions = drive(sim, Goal(goal_xy, kind="target"), 300, stop_at_goal=True)
    assert decisions[-1].action == Action.STOP
    assert math.hypot(sim.pose.x - goal_xy[0], sim.pose.y - goal_xy[1]) <= 0.1
    assert any(p.x > 4.5 for p in sim.trail)


def test_cruise_pitch_first() -> None:
    sim = PointRobot(wall_with_gap(), Pose(1.0, 1.0, 0.0), pitch=0.0)
    policy = FmmLocalPolicy(LocalPolicyConfig(cruise_pitch_deg=-30), sim.robot)
    goal = Goal((5.0, 1.0), kind="frontier")
    first = policy.act(sim.pose, 0.0, goal, sim.snapshot(), False, False)
    assert first.action == Action.LOOK_DOWN
    assert (
        policy.act(sim.pose, math.radians(-60), goal, sim.snapshot(), False, False).action == Action.LOOK_UP
    )
    settled = policy.act(sim.pose, math.radians(-30), goal, sim.snapshot(), False, False)
    assert settled.action not in (Action.LOOK_UP, Action.LOOK_DOWN)
    # a target right here: the pitch still comes first, STOP after
    here = Goal((1.0, 1.0), kind="target")
    assert policy.act(sim.pose, 0.0, here, sim.snapshot(), False, True).action == Action.LOOK_DOWN
    assert policy.act(sim.pose, math.radians(-30), here, sim.snapshot(), False, True).action == Action.STOP


def test_stuck_detection_triggers_recovery_when_blocked() -> None:
    cfg = LocalPolicyConfig(stuck_steps=8)
    sim = PointRobot(wall_with_gap(), Pose(1.0, 1.0, 0.0), pitch=math.radians(-30), blocked=True)
    policy = FmmLocalPolicy(cfg, sim.robot)
    goal = Goal((5.0, 1.0), kind="frontier")
    decisions = drive(sim, goal, 12, policy=policy)
    stuck_at = [i for i, d in enumerate(decisions) if d.stuck]
    assert stuck_at and stuck_at[0] <= cfg.stuck_steps
    after = decisions[stuck_at[0] :]
    assert after[0].info["mode"] == "recovery"
    assert after[0].action in (Action.TURN_LEFT, Action.TURN_RIGHT)
    assert all(d.info["mode"] == "recovery" for d in after[: 3 + 1])
    assert policy.counters["collisions"] >= 3


def test_stuck_on_no_progress_without_collisions() -> None:
    cfg = LocalPolicyConfig(stuck_steps=6)
    sim = PointRobot(wall_with_gap(), Pose(1.0, 1.0, 0.0), pitch=math.radians(-30))
    policy = FmmLocalPolicy(cfg, sim.robot)
    goal = Goal((5.0, 1.0), kind="frontier")
    # the robot's actions are ignored (it never moves) but nothing reports a collision
    flags = [policy.act(sim.pose, sim.pitch, goal, sim.snapshot(), False, False).stuck for _ in range(8)]
    assert True in flags and flags.index(True) <= cfg.stuck_steps


def test_turning_towards_new_goals_is_not_stuck() -> None:
    sim = PointRobot(wall_with_gap(), Pose(2.0, 1.5, 0.0), pitch=math.radians(-30))
    policy = FmmLocalPolicy(LocalPolicyConfig(stuck_steps=8), sim.robot)
    # the goal swaps sides every 3 steps: the robot mostly turns in place, which is not being stuck
    decisions = []
    for t in range(18):
        goal = Goal((5.0, 1.5) if (t // 3) % 2 == 0 else (0.5, 1.5), kind="frontier")
        d = policy.act(sim.pose, sim.pitch, goal, sim.snapshot(), sim.collided, False)
        decisions.append(d)
        sim.step(d.action)
    assert not any(d.stuck for d in decisions)


def test_unreachable_goal_heads_to_nearest_reachable_cell() -> None:
    world = wall_with_gap()
    world[80:100, 20] = world[80:100, 40] = world[80, 20:41] = world[100, 20:41] = True  # closed box
    sim = PointRobot(world, Pose(1.0, 1.0, 0.0), pitch=math.radians(-30))
    decisions = drive(sim, Goal((1.5, 4.5), kind="frontier"), 300)
    assert decisions[-1].reached
    assert decisions[-1].info["substitute"]
    # the nearest reachable cells are just outside the box walls
    assert math.hypot(sim.pose.x - 1.5, sim.pose.y - 4.5) < 1.2


def test_collisions_with_unmapped_obstacles_are_remembered_and_avoided() -> None:
    hidden = np.zeros((120, 120), bool)
    hidden[20:60, 48:52] = True  # an invisible wall across the straight route (gap to its north)
    world = wall_with_gap()
    sim = PointRobot(world, Pose(1.0, 2.0, 0.0), pitch=math.radians(-30), hidden=hidden)
    policy = FmmLocalPolicy(LocalPolicyConfig(), sim.robot)
    decisions = drive(sim, Goal((4.0, 1.5), kind="frontier"), 300, policy=policy)
    assert decisions[-1].reached
    assert 1 <= policy.counters["collisions"] <= 20  # it feels its way along the unseen wall
    after_bump = [
        d for prev, d in zip(decisions, decisions[1:], strict=False) if prev.action == Action.MOVE_FORWARD
    ]
    assert any(d.info.get("replanned") for d in after_bump)


def test_precomputed_traversible_gives_the_same_actions() -> None:
    from conav.planning.geodesic import traversible_grid

    runs = []
    for shared in (False, True):
        sim = PointRobot(wall_with_gap(), Pose(1.0, 1.0, 0.3), pitch=math.radians(-30))
        policy = FmmLocalPolicy(LocalPolicyConfig(), sim.robot)
        actions = []
        for _ in range(40):
            snap = sim.snapshot()
            trav = traversible_grid(snap, 0.2) if shared else None
            d = policy.act(sim.pose, sim.pitch, Goal((1.0, 5.0)), snap, sim.collided, False, traversible=trav)
            actions.append(d.action)
            sim.step(d.action)
        runs.append(actions)
    assert runs[0] == runs[1]


def test_squeezes_through_a_gap_narrower_than_the_planning_margin() -> None:
    # 0.4 m gap: shut by the 0.2 m planning inflation, passable for the 0.18 m robot
    world = np.zeros((120, 120), bool)
    world[0, :] = world[-1, :] = world[:, 0] = world[:, -1] = True
    world[59:61, :] = True
    world[59:61, 56:64] = False
    sim = PointRobot(world, Pose(3.0, 1.5, math.pi / 2), pitch=math.radians(-30))
    decisions = drive(sim, Goal((3.0, 4.5), kind="frontier"), 200)
    assert decisions[-1].reached
    assert any(d.info.get("squeezed") for d in decisions)
    assert not decisions[-1].info["substitute"]


def test_hold_looks_around_then_tries_to_get_out() -> None:
    cfg = LocalPolicyConfig(stuck_steps=4)
    sim = PointRobot(wall_with_gap(), Pose(1.0, 1.0, 0.0), pitch=math.radians(-30))
    policy = FmmLocalPolicy(cfg, sim.robot)
    hold = Goal((1.0, 1.0), kind="hold")
    decisions = []
    for _ in range(3 * cfg.stuck_steps + 2):
        d = policy.act(sim.pose, sim.pitch, hold, sim.snapshot(), sim.collided, False)
        decisions.append(d)
        sim.step(d.action)
    assert all(d.action == Action.TURN_LEFT for d in decisions[: 3 * cfg.stuck_steps])
    assert any(d.stuck for d in decisions)
    assert any(d.action == Action.MOVE_FORWARD for d in decisions) or decisions[-1].info["mode"] == "recovery"
    assert not any(d.action == Action.STOP for d in decisions)
