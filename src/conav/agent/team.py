"""The team loop: perception -> team map -> frontiers -> global assignment -> local policy, for N robots.

It knows only contracts (core.interfaces) and the component factories chosen by name from the config.
Events that trigger a new global assignment besides the periodic one: the episode start, a robot
reached its goal, a robot's frontier vanished, a robot is stuck, the target was found.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from conav.agent.second_opinion import make_opinion, opinion_llr
from conav.agent.state import StepTimings, TeamState, near_any
from conav.agent.verification import CandidateBook, in_close_view, look_turn, shows_target
from conav.core.config import TeamConfig
from conav.core.geometry import MapGeometry, wrap_angle
from conav.core.interfaces import (
    Assignment,
    Detector,
    GlobalPlanner,
    Goal,
    MapSnapshot,
    PlanningContext,
    RobotState,
    TargetObject,
)
from conav.core.types import Action, Detection, Observation
from conav.mapping.frontiers import extract_frontiers
from conav.mapping.targets import EvidenceSettings
from conav.mapping.team_map import TeamMap
from conav.planning.geodesic import traversible_grid
from conav.planning.local import FmmLocalPolicy
from conav.planning.stopping import choose_stop_goal

#: a frontier goal counts as vanished when no frontier cell is left within this radius of it (metres)
FRONTIER_VANISH_RADIUS = 0.5
#: events that trigger a team decision at once (others wait for PlannerConfig.event_replan_gap)
URGENT_EVENTS = frozenset({"start", "target_found", "target_lost", "stop_rejected", "team_changed"})
#: a STOP is confirmed only when the stopping robot's own frame shows the target this close (metres)
STOP_VIEW_DISTANCE = 1.5
#: turns a robot at its stopping cell makes looking for the target before the cell is given up
STOP_SEARCH_TURNS = 12
#: cells within this radius of a given-up stopping cell are not offered again (metres)
REJECT_RADIUS = 0.3
#: a stopping robot that spent this many steps within NEAR_STOP_CIRCLE of its stopping cell without
#: landing on it (noisy actuation makes 25 cm steps miss a 10 cm target) keeps re-approaching the
#: cell and confirms the target as soon as its pose estimate is within NEAR_STOP_RADIUS of it (the
#: stopping cell lies that deep inside the cells that see the target: stopping.DEPTH_MARGIN_M); after
#: NEAR_STOP_GIVE_UP such steps anywhere within NEAR_STOP_CIRCLE will do
NEAR_STOP_STEPS = 12
NEAR_STOP_RADIUS = 0.15
NEAR_STOP_CIRCLE = 0.3
NEAR_STOP_GIVE_UP = 48


class TeamAgent:
    """Drives N robots from their observations to actions."""

    def __init__(
        self,
        config: TeamConfig,
        geometry: MapGeometry,
        detector: Detector,
        planner: GlobalPlanner,
        floor_z: float = 0.0,
    ) -> None:
        self.config = config
        self.geometry = geometry
        self.detector = detector
        self.planner = planner
        self.floor_z = floor_z
        self.timings = StepTimings()
        self.state = TeamState()
        self.team_map: TeamMap | None = None
        self.policies: list[FmmLocalPolicy] = []
        self.target_category = ""
        self.rng = np.random.default_rng(0)
        self._events: set[str] = set()
        self._snapshot: MapSnapshot | None = None
        self._detections: dict[int, list[Detection]] = {}
        #: (reached, stuck) of each robot's last local decision, reported to the planners
        self._last_decisions: dict[int, tuple[bool, bool]] = {}
        self._traversible: NDArray[np.bool_] | None = None
        #: the actions of the last ``act`` (for recorders)
        self.last_actions: list[Action] = []
        #: rejected candidates and the close look in progress (``verify.enabled``)
        self.book = CandidateBook(config.verify)
        #: the second opinion at the close look (``verify.verifier``), and the questions asked this episode
        self.opinion = make_opinion(config, np.random.default_rng(config.seed))
        self._opinions = 0

    # ------------------------------------------------------------------ episode
    def reset(self, num_robots: int, target_category: str, rng: np.random.Generator) -> None:
        cfg = self.config
        self.rng = rng
        self.target_category = target_category
        self.team_map = TeamMap(
            self.geometry,
            cfg.map,
            num_robots,
            floor_z=self.floor_z,
            footprint_radius=cfg.robot.radius,
            max_range=cfg.sensor.max_depth,
            evidence=EvidenceSettings.from_config(cfg) if cfg.verify.enabled else None,
        )
        self.book = CandidateBook(cfg.verify)
        self._opinions = 0
        if self.opinion is not None:
            self.opinion.reset()
        self.policies = [FmmLocalPolicy(cfg.local, cfg.robot) for _ in range(num_robots)]
        for p in self.policies:
            p.reset()
        self.detector.reset(np.random.default_rng(rng.integers(2**63)))
        self.planner.reset(num_robots, np.random.default_rng(rng.integers(2**63)))
        self.state = TeamState()
        self.timings = StepTimings()
        self._events = {"start"}
        self._last_decisions = {}
        self._detections = {}

    @property
    def snapshot(self) -> MapSnapshot | None:
        return self._snapshot

    @property
    def detections(self) -> dict[int, list[Detection]]:
        """Each robot's detections in its last integrated frame (for viewers; do not modify)."""
        return self._detections

    # ------------------------------------------------------------------ step
    def observe(self, observations: Sequence[Observation]) -> None:
        """Integrate frames into the team map without acting (e.g. frames buffered before the robots'
        frames were aligned)."""
        assert self.team_map is not None, "reset() first"
        self._integrate(observations)

    def act(self, observations: Sequence[Observation]) -> list[Action]:
        """Actions for the robots of ``observations`` (all robots, or the subset whose data is fresh:
        a change of that subset triggers a new team decision)."""
        assert self.team_map is not None, "reset() first"
        cfg = self.config
        st = self.state
        st.step = observations[0].step
        self._integrate(observations)
        snap = self.team_map.snapshot()
        self._snapshot = snap
        traversible = traversible_grid(snap, cfg.local.inflation_radius)
        self._traversible = traversible
        robots = self._robot_states(observations)

        t0 = time.perf_counter()
        robot_cells = [self.geometry.pose_cell(r.pose) for r in robots]
        st.frontiers = extract_frontiers(
            snap, cfg.frontier, traversible, robot_cells, max_frontiers=cfg.planner.max_frontiers
        )
        self.timings.frontiers.append(time.perf_counter() - t0)

        self._update_target(snap, robots, traversible)
        self._check_vanished(robots)

        t0 = time.perf_counter()
        since = st.step - st.last_plan_step
        periodic = since >= cfg.planner.replan_every
        # robot events (reached, vanished, stuck) of one step are coalesced: with many robots they would
        # otherwise trigger a whole-team decision nearly every step
        eventful = bool(self._events & URGENT_EVENTS) or (
            bool(self._events) and since >= cfg.planner.event_replan_gap
        )
        ids = [r.robot_id for r in robots]
        changed = st.assignment is not None and ids != st.assigned_ids
        if changed:
            self._events.add("team_changed")
            eventful = True
        if eventful or periodic or st.assignment is None:
            events = set(self._events) or {"periodic"}
            ctx = PlanningContext(
                step=st.step,
                target_category=self.target_category,
                map=snap,
                frontiers=st.frontiers,
                robots=robots,
                previous=None if changed else st.assignment,
                events=events,
                traversible=traversible,
                rng=self.rng,
            )
            st.assignment = self.planner.assign(ctx)
            st.assigned_ids = ids
            st.last_plan_step = st.step
            st.plans += 1
            self._events = set()
        self.timings.global_plan.append(time.perf_counter() - t0)
        assert st.assignment is not None

        t0 = time.perf_counter()
        actions: list[Action] = []
        for obs, robot in zip(observations, robots, strict=True):
            rid = obs.robot_id
            goal = self._goal_for(rid, st.assignment)
            robot.goal = goal
            self._count_near_stop(obs, goal)
            at_stop = self._stop_search(obs, goal)
            if at_stop is not None:
                actions.append(at_stop)
                continue
            decision = self.policies[rid].act(
                obs.pose,
                obs.camera_pitch,
                goal,
                snap,
                obs.collided,
                stop_at_goal=goal.kind == "target",
                traversible=traversible,
            )
            if decision.action == Action.STOP:
                # at the stopping cell: from now on the team loop confirms the target before stopping
                st.stop_searching = True
                decision.action = self._stop_search(obs, goal) or self._confirm_stop(obs)
            self._last_decisions[rid] = (decision.reached, decision.stuck)
            if goal.kind == "sample" and st.approach_robot == rid and decision.reached:
                st.approach_robot = None  # came closer without finding a stopping cell: explore on
                st.approached.add(rid)
            if decision.reached and goal.kind != "target":
                self._events.add("reached")
            if decision.stuck:
                self._events.add("stuck")
                st.stuck_events += 1
            actions.append(decision.action)
        self.timings.local_plan.append(time.perf_counter() - t0)
        st.robots = robots
        self.last_actions = list(actions)
        return actions

    # ------------------------------------------------------------------ pieces
    def _integrate(self, observations: Sequence[Observation]) -> None:
        assert self.team_map is not None
        robot = self.config.robot
        for obs in observations:
            t_wait = time.perf_counter()
            obs.ready()
            t0 = time.perf_counter()
            detections = self.detector.detect(obs)
            self._detections[obs.robot_id] = detections
            t1 = time.perf_counter()
            self.team_map.update(obs, detections, self.target_category)
            if obs.collided:
                self.team_map.mark_collision(obs.pose, robot.radius, robot.forward_step, obs.robot_id)
            t2 = time.perf_counter()
            self.timings.frame_wait.append(t0 - t_wait)
            self.timings.perception.append(t1 - t0)
            self.timings.map_update.append(t2 - t1)

    def _robot_states(self, observations: Sequence[Observation]) -> list[RobotState]:
        previous = {r.robot_id: r for r in self.state.robots}
        robots = []
        for obs in observations:
            old = previous.get(obs.robot_id)
            length = 0.0 if old is None else old.path_length + old.pose.distance_to(obs.pose)
            reached, stuck = self._last_decisions.get(obs.robot_id, (False, False))
            robots.append(
                RobotState(obs.robot_id, obs.pose, old.goal if old else None, length, reached, stuck)
            )
        return robots

    def _update_target(
        self, snap: MapSnapshot, robots: list[RobotState], traversible: NDArray[np.bool_]
    ) -> None:
        st = self.state
        confirmed = [t for t in snap.confirmed_targets if t.category == self.target_category]
        if snap.targets and st.target_seen_step is None:
            st.target_seen_step = st.step
        verify = self.config.verify.enabled
        kept = confirmed
        if verify:
            kept = [t for t in confirmed if self.book.eligible(t, keep=True)]
            confirmed = [t for t in kept if self.book.eligible(t)]
        agreement = self.config.map.target_min_agreement > 0 or verify
        if agreement and st.target is not None and not near_any(st.target, kept):
            if verify and st.stop_searching:
                self.book.reject(st.target, st.step)  # its belief fell in the close look: marked
            self._drop_target()  # it lost its confirmation (the agreement check, or its belief)
        if st.target is not None:
            confirmed = confirmed or kept
        if not confirmed:
            return
        # keep the target being approached while it stays confirmed; else the largest-support one (with
        # verification: the most believed, candidates trusted enough to stop at counting as equal)
        rank = self.book.rank if verify else (lambda t: (t.points, t.frames))
        target = max(confirmed, key=rank)
        if st.target is not None:
            cx, cy = st.target.centre_xy
            same = [t for t in kept if math.hypot(t.centre_xy[0] - cx, t.centre_xy[1] - cy) < 0.75]
            if same:
                target = max(same, key=rank)
        newly_found = st.target is None
        st.target = target
        rechoose = st.step - st.stop_chosen_step >= self.config.planner.replan_every
        if newly_found or st.stop_robot is None or rechoose or "stuck" in self._events:
            st.stop_chosen_step = st.step
            candidates = self._without_rejected(traversible)
            # the robot already on its way keeps the job (a new stopping cell for it) unless it has none;
            # every replanning period the whole team is considered again
            keep = st.stop_robot is not None and not rechoose
            pool = [r for r in robots if r.robot_id == st.stop_robot] if keep else robots
            max_d = self.config.local.stop_max_distance
            cam = self.config.robot.camera_height
            choice = choose_stop_goal(snap, target, pool, candidates, max_d, cam)
            if choice is None and keep:
                choice = choose_stop_goal(snap, target, robots, candidates, max_d, cam)
            if choice is not None:
                if (st.stop_robot, st.stop_goal) != choice:
                    st.stop_search_turns = 0
                    st.stop_searching = False
                    st.near_stop_steps = 0
                    self.book.end_look()
                st.stop_robot, st.stop_goal = choice
                st.approach_robot = None
            elif st.stop_robot is None:
                # no stopping cell known yet: send the nearest robot towards the object to see more of it
                cx, cy = target.centre_xy
                free = [r for r in robots if r.robot_id not in st.approached]
                nearest = min(free, key=lambda r: float(np.hypot(r.pose.x - cx, r.pose.y - cy)), default=None)
                st.approach_robot = None if nearest is None else nearest.robot_id
        if newly_found:
            self._events.add("target_found")

    def _drop_target(self) -> None:
        """Forget the target and its stopping job; the team explores again."""
        st = self.state
        st.target = None
        st.stop_robot = st.stop_goal = st.approach_robot = None
        st.stop_search_turns = 0
        st.stop_searching = False
        self.book.end_look()
        self._events.add("target_lost")  # a team decision at once, without the stopping job

    def _sees_target(self, obs: Observation) -> bool:
        """Does this robot's own current frame show the target category, close enough to stop?"""
        cfg = self.config
        min_pixels, max_depth = cfg.perception.min_pixels, STOP_VIEW_DISTANCE
        if cfg.verify.enabled:  # the close look: the object large in view
            min_pixels = max(min_pixels, int(cfg.verify.close_min_share * obs.depth.size))
            max_depth = cfg.verify.close_distance
        dets = self._detections.get(obs.robot_id, [])
        return shows_target(obs, dets, self.target_category, min_pixels, max_depth)

    def _count_near_stop(self, obs: Observation, goal: Goal) -> None:
        """Start confirming the target when the stopping robot, having circled its stopping cell for
        long, is close to it (or has circled it for very long)."""
        st = self.state
        if goal.kind != "target" or st.stop_robot != obs.robot_id or st.stop_searching:
            return
        dist = math.hypot(goal.xy[0] - obs.pose.x, goal.xy[1] - obs.pose.y)
        st.near_stop_steps = st.near_stop_steps + 1 if dist <= NEAR_STOP_CIRCLE else 0
        if st.near_stop_steps >= NEAR_STOP_GIVE_UP or (
            st.near_stop_steps >= NEAR_STOP_STEPS and dist <= NEAR_STOP_RADIUS
        ):
            st.stop_searching = True

    def _stop_search(self, obs: Observation, goal: Goal) -> Action | None:
        """At its stopping cell the stopping robot levels its camera (view points are defined for a
        level camera), then STOPs with the target in view or turns to look for it; None elsewhere."""
        st = self.state
        if goal.kind != "target" or st.stop_robot != obs.robot_id or not st.stop_searching:
            return None
        if obs.camera_pitch < -1e-6:
            return Action.LOOK_UP
        if obs.camera_pitch > 1e-6:
            return Action.LOOK_DOWN
        return self._confirm_stop(obs)

    def _confirm_stop(self, obs: Observation) -> Action:
        """STOP only with the target in view; otherwise turn to look for it, then give the cell up."""
        st = self.state
        if self.config.verify.enabled and st.target is not None:
            verdict = self._close_look(obs, st.target)
            if verdict is not None:
                return verdict
        elif self._sees_target(obs):
            return Action.STOP
        st.stop_search_turns += 1
        if st.stop_search_turns > STOP_SEARCH_TURNS and st.stop_goal is not None:
            st.rejected_stops.append(st.stop_goal.xy)
            st.stop_robot, st.stop_goal, st.stop_search_turns = None, None, 0
            st.stop_searching = False
            st.near_stop_steps = 0
            self._events.add("stop_rejected")
            return Action.TURN_LEFT
        target = st.target
        if target is None:
            return Action.TURN_LEFT
        bearing = np.arctan2(target.centre_xy[1] - obs.pose.y, target.centre_xy[0] - obs.pose.x)
        error = wrap_angle(float(bearing) - obs.pose.yaw)
        if abs(error) < np.radians(15) or st.stop_search_turns > 3:
            # facing it (or the bearing did not help): sweep to the left
            return Action.TURN_LEFT
        return Action.TURN_LEFT if error > 0 else Action.TURN_RIGHT

    def _close_look(self, obs: Observation, target: TargetObject) -> Action | None:
        """The verification at the stopping cell: STOP, a turn that keeps the candidate in view, or
        None (not in view: search for it as without verification)."""
        st = self.state
        cfg = self.config
        book = self.book
        shows = self._sees_target(obs)
        in_view = shows or in_close_view(
            obs, target, self.geometry, math.radians(cfg.sensor.hfov_deg), cfg.verify.close_distance
        )
        book.look(target, in_view)
        if shows and self.opinion is not None and not book.asked and self.team_map is not None:
            book.asked = True  # once per look, verify.verifier_max_calls per episode
            dets = self._detections.get(obs.robot_id, [])
            llr = opinion_llr(self.opinion, obs, dets, self.target_category, cfg.verify, self._opinions)
            self._opinions += 1
            if llr:
                self.team_map.add_belief(self.target_category, np.asarray(target.cells), llr)
                target = dataclasses.replace(target, belief=target.belief + llr)
        if book.passes(target, shows):
            return Action.STOP
        if book.failed(target):
            book.reject(target, st.step)
            if st.stop_goal is not None:
                st.rejected_stops.append(st.stop_goal.xy)
            self._drop_target()
            self._events.add("stop_rejected")
            return Action.TURN_LEFT
        if not in_view or book.exhausted:
            return None  # search for it as without verification (then give the stopping cell up)
        turn = look_turn(obs, target)
        if turn is None:
            return Action.LOOK_DOWN  # another view without moving; the camera is levelled again next
        st.stop_search_turns += 1
        return Action.TURN_LEFT if turn else Action.TURN_RIGHT

    def _without_rejected(self, traversible: NDArray[np.bool_]) -> NDArray[np.bool_]:
        if not self.state.rejected_stops:
            return traversible
        out = traversible.copy()
        g = self.geometry
        k = int(np.ceil(REJECT_RADIUS / g.resolution))
        for x, y in self.state.rejected_stops:
            r, c = g.world_to_cell(x, y)
            r0, r1 = max(int(r) - k, 0), min(int(r) + k + 1, g.rows)
            c0, c1 = max(int(c) - k, 0), min(int(c) + k + 1, g.cols)
            out[r0:r1, c0:c1] = False
        return out

    def _goal_for(self, robot_id: int, assignment: Assignment) -> Goal:
        st = self.state
        if st.stop_robot == robot_id and st.stop_goal is not None:
            return st.stop_goal
        if st.target is not None and st.approach_robot == robot_id:
            return Goal(st.target.centre_xy, kind="sample")
        ids = self.state.assigned_ids
        k = ids.index(robot_id) if robot_id in ids else len(assignment.goals)
        if k < len(assignment.goals):
            return assignment.goals[k]
        return Goal((0.0, 0.0), kind="hold")

    def _check_vanished(self, robots: list[RobotState]) -> None:
        st = self.state
        if st.assignment is None:
            return
        if not st.frontiers:
            if any(g.kind == "frontier" for g in st.assignment.goals):
                self._events.add("vanished")
            return
        cells = np.concatenate([f.cells for f in st.frontiers], axis=0)
        fx, fy = self.geometry.cell_to_world(cells[:, 0], cells[:, 1])
        for goal in st.assignment.goals:
            if goal.kind != "frontier":
                continue
            d2 = (fx - goal.xy[0]) ** 2 + (fy - goal.xy[1]) ** 2
            if float(d2.min()) > FRONTIER_VANISH_RADIUS**2:
                self._events.add("vanished")
                return

    def episode_info(self) -> dict[str, Any]:
        st = self.state
        return {
            "target_seen": st.target_seen_step is not None,
            "target_seen_step": st.target_seen_step,
            "target_confirmed": st.target is not None,
            "plans": st.plans,
            "stuck_events": st.stuck_events,
            "target_xy": None if st.target is None else [round(v, 3) for v in st.target.centre_xy],
            **(self.opinion.stats() if self.opinion is not None else {}),
            "candidates_rejected": len(self.book.rejected),
            "rejected_xy": [[round(r.centre_xy[0], 3), round(r.centre_xy[1], 3)] for r in self.book.rejected],
        }
