"""What the team loop remembers between steps, and its per-stage timings."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from conav.core.interfaces import Assignment, Frontier, Goal, RobotState, TargetObject


@dataclass
class StepTimings:
    """Per-stage wall times (seconds) of the team loop, summed over an episode."""

    #: waiting for an observation's images (a simulator renders a robot's frame while the loop works on
    #: the robot before; zero for frames that are there already)
    frame_wait: list[float] = field(default_factory=list)
    perception: list[float] = field(default_factory=list)
    map_update: list[float] = field(default_factory=list)
    frontiers: list[float] = field(default_factory=list)
    global_plan: list[float] = field(default_factory=list)
    local_plan: list[float] = field(default_factory=list)


@dataclass
class TeamState:
    """What the loop remembers between steps (exposed for visualisation and results)."""

    step: int = 0
    robots: list[RobotState] = field(default_factory=list)
    assignment: Assignment | None = None
    #: robot ids the assignment's goals belong to, in order (a real team may act with a subset)
    assigned_ids: list[int] = field(default_factory=list)
    frontiers: list[Frontier] = field(default_factory=list)
    #: robot sent to stop next to the found target, and its stopping goal
    stop_robot: int | None = None
    stop_goal: Goal | None = None
    #: robot sent towards the target while no stopping cell with a view of it is known yet
    approach_robot: int | None = None
    #: robots that went towards the target and arrived without a stopping cell: not sent again
    approached: set[int] = field(default_factory=set)
    target: TargetObject | None = None
    target_seen_step: int | None = None
    #: stopping cells given up because the target was not in view from them
    rejected_stops: list[tuple[float, float]] = field(default_factory=list)
    stop_search_turns: int = 0
    #: consecutive steps the stopping robot has been within NEAR_STOP_RADIUS of its stopping cell
    near_stop_steps: int = 0
    #: the stopping robot reached its cell (its local policy said STOP) and now confirms the target
    stop_searching: bool = False
    #: step at which the stopping robot and cell were last chosen (they are kept for a replanning
    #: period: distance estimates through unknown space change as the map grows, and churn costs more)
    stop_chosen_step: int = -(10**9)
    last_plan_step: int = -(10**9)
    plans: int = 0
    stuck_events: int = 0


def near_any(target: TargetObject, objects: list[TargetObject], radius: float = 0.75) -> bool:
    """Whether any of ``objects`` has its centre within ``radius`` (m) of ``target``'s."""
    cx, cy = target.centre_xy
    return any(math.hypot(t.centre_xy[0] - cx, t.centre_xy[1] - cy) < radius for t in objects)
