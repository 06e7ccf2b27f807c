"""N-robot simulator of the embedded scene: simultaneous discrete actions, collisions, RGB-D frames.

Rules (DESIGN.md): every robot acts at every step; MOVE_FORWARD moves ``robot.forward_step`` along the
heading unless the navigability grid blocks it (the robot stops at the last free 2.5 cm sub-step; with
``noise.actuation.sliding`` it slides along the obstacle instead); turns change yaw by
``robot.turn_deg`` (left = +yaw); LOOK_UP / LOOK_DOWN change the camera pitch by ``robot.tilt_deg``
within [min_pitch_deg, max_pitch_deg]. When any robot issues STOP nobody moves and the episode ends; it
also ends after ``max_steps`` steps.

Errors (``config.noise``, all off by default): actuation noise changes what each action really does
(``conav.sim.motion``), the localisation model makes the pose a robot believes (``Observation.pose``)
differ from the true one, and sensor noise corrupts depth and colour (``conav.sim.noise``). Each robot
has its own generators, seeded from the episode seed.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from conav.core.config import TeamConfig
from conav.core.errors import InputError
from conav.core.geometry import wrap_angle
from conav.core.types import Action, Episode, Observation, Pose
from conav.sim.frame_chain import DeferredObservation, FrameChain, FrameRequest
from conav.sim.motion import ActuationNoise, Localiser, Motion
from conav.sim.navigability import NavGrid
from conav.sim.noise import SensorNoise
from conav.sim.render.factory import Renderer, make_renderer
from conav.sim.scene import Scene

#: longest sub-step (metres) at which a forward move is checked against the grid
SUB_STEP = 0.025
#: robots 1.. get start headings at least this far (degrees) from every earlier robot's
MIN_YAW_SEPARATION_DEG = 20.0


def start_yaws(first_yaw: float, num_robots: int, rng: np.random.Generator) -> list[float]:
    """Robot 0 keeps ``first_yaw``; the others draw uniform yaws in [0, 2 pi), redrawn while within
    20 degrees of an earlier robot's."""
    sep = math.radians(MIN_YAW_SEPARATION_DEG)
    yaws = [float(first_yaw)]
    for _ in range(1, num_robots):
        for _attempt in range(1000):
            y = float(rng.uniform(0.0, 2.0 * math.pi))
            if all(abs(wrap_angle(y - o)) >= sep for o in yaws):
                break
        yaws.append(y)
    return yaws


class MultiRobotSim:
    """The embedded simulator, implementing :class:`conav.core.interfaces.MultiRobotEnv`."""

    def __init__(
        self,
        scene: Scene,
        config: TeamConfig,
        renderer: Renderer | None = None,
        navgrid: NavGrid | None = None,
    ) -> None:
        self.scene = scene
        self.config = config
        self._own_renderer = renderer is None
        self.renderer = renderer if renderer is not None else make_renderer(scene)
        rc = config.robot
        self.navgrid = (
            navgrid
            if navgrid is not None
            else NavGrid.build(scene, robot_radius=rc.radius, robot_height=rc.height, renderer=self.renderer)
        )
        self._episode: Episode | None = None
        self._poses: list[Pose] = []
        self._believed: list[Pose] = []
        self._pitches: list[float] = []
        self._paths: list[list[tuple[float, float]]] = []
        self._collided: list[bool] = []
        self._step = 0
        self._stop_robot: int | None = None
        self._over = True
        self._actuation: list[ActuationNoise] = []
        self._localisers: list[Localiser] = []
        self._sensors: list[SensorNoise] = []
        self._start = (0.0, 0.0)
        #: the current step's frames, with each robot's ground-truth instance-id image (kept here, not in
        #: observations)
        self._chain: FrameChain | None = None

    # ------------------------------------------------------------ properties
    @property
    def num_robots(self) -> int:
        return len(self._poses)

    @property
    def episode_over(self) -> bool:
        return self._over

    @property
    def step_count(self) -> int:
        return self._step

    @property
    def stop_called(self) -> bool:
        return self._stop_robot is not None

    @property
    def stop_robot(self) -> int | None:
        """Lowest id of the robots that issued STOP (None when nobody did)."""
        return self._stop_robot

    @property
    def true_poses(self) -> list[Pose]:
        return list(self._poses)

    def instance_image(self, obs: Observation) -> NDArray[np.int32]:
        """The ground-truth instance-id image of the frame ``obs`` came from (the oracle detector's
        :data:`conav.core.types.InstanceSource`); only the current step's frames are kept."""
        rid = obs.robot_id
        team = 0 if self._chain is None else len(self._chain.instances)
        if self._chain is None or not 0 <= rid < team:
            raise InputError(f"simulator: no robot {rid} (team of {team})")
        if obs.step != self._step:
            raise InputError(
                f"simulator: instance image of step {obs.step} asked for at step {self._step} (only the "
                "current frame is kept)"
            )
        return self._chain.instance(rid)

    @property
    def believed_poses(self) -> list[Pose]:
        return list(self._believed)

    @property
    def pitches(self) -> list[float]:
        return list(self._pitches)

    @property
    def paths(self) -> list[list[tuple[float, float]]]:
        """True (x, y) per robot per step, start included."""
        return [list(p) for p in self._paths]

    @property
    def start_xy(self) -> tuple[float, float]:
        """Where the robots started: the episode start, moved onto the grid if it was just off it."""
        return self._start

    @property
    def episode(self) -> Episode | None:
        return self._episode

    def path_lengths(self) -> list[float]:
        out = []
        for p in self._paths:
            a = np.asarray(p, dtype=np.float64)
            out.append(float(np.hypot(*np.diff(a, axis=0).T).sum()) if len(a) > 1 else 0.0)
        return out

    # ----------------------------------------------------------------- reset
    def reset(self, episode: Episode, num_robots: int, seed: int) -> list[Observation]:
        if num_robots < 1:
            raise InputError(f"simulator: num_robots must be >= 1, got {num_robots}")
        self._episode = episode
        rng = np.random.default_rng(seed)
        x, y = float(episode.start_position[0]), float(episode.start_position[1])
        # a start slightly off this grid (e.g. a Habitat episode near a wall) would leave the robots
        # unable to move: start on the nearest navigable cell within 0.5 m instead
        snapped = self.navgrid.snap(x, y, max_dist=0.5)
        if snapped is not None:
            x, y = snapped
        self._start = (x, y)
        yaws = start_yaws(episode.start_yaw, num_robots, rng)
        self._poses = [Pose(x, y, wrap_angle(yw)) for yw in yaws]
        self._pitches = [0.0] * num_robots
        self._paths = [[(x, y)] for _ in range(num_robots)]
        self._collided = [False] * num_robots
        self._step = 0
        self._stop_robot = None
        self._over = False
        # every error model has its own stream per robot, so that none changes the start headings or
        # another model's draws
        cfg, sc = self.config, self.config.sensor
        noise = cfg.noise
        self._actuation = [
            ActuationNoise(noise.actuation, np.random.default_rng([seed, 2, i])) for i in range(num_robots)
        ]
        self._localisers = [
            Localiser(noise.localisation, np.random.default_rng([seed, 1, i]), cfg.odometry_noise)
            for i in range(num_robots)
        ]
        self._believed = [loc.reset(p) for loc, p in zip(self._localisers, self._poses, strict=True)]
        self._sensors = [
            SensorNoise(noise, sc.intrinsics, sc.min_depth, sc.max_depth, np.random.default_rng([seed, 3, i]))
            for i in range(num_robots)
        ]
        return self._observe()

    def place(self, robot_id: int, pose: Pose, pitch: float | None = None) -> None:
        """Teleport a robot (true and believed pose) for scripted scenarios; paths are not extended."""
        if not 0 <= robot_id < self.num_robots:
            raise InputError(f"simulator: no robot {robot_id} (team of {self.num_robots})")
        self._poses[robot_id] = pose
        self._believed[robot_id] = self._localisers[robot_id].reset(pose)
        if pitch is not None:
            self._pitches[robot_id] = float(pitch)

    # ------------------------------------------------------------------ step
    def step(self, actions: Sequence[Action | None]) -> list[Observation]:
        """Apply one action per robot; ``None`` holds a robot still (e.g. one that is offline)."""
        if self._over:
            raise RuntimeError("simulator: step() after the episode is over; call reset()")
        if len(actions) != self.num_robots:
            raise InputError(f"simulator: got {len(actions)} actions for {self.num_robots} robots")
        acts = [None if a is None else Action(int(a)) for a in actions]
        self._step += 1
        stoppers = [i for i, a in enumerate(acts) if a == Action.STOP]
        if stoppers:
            self._stop_robot = stoppers[0]
            self._collided = [False] * self.num_robots
            self._over = True
        else:
            for i, a in enumerate(acts):
                if a is None:
                    self._collided[i] = False
                else:
                    self._apply(i, a)
            if self._step >= self.config.max_steps:
                self._over = True
        for i, p in enumerate(self._poses):
            self._paths[i].append((p.x, p.y))
        return self._observe()

    def _apply(self, i: int, action: Action) -> None:
        rc = self.config.robot
        pose = self._poses[i]
        self._collided[i] = False
        if action == Action.MOVE_FORWARD:
            self._collided[i] = self._execute(i, pose, self._actuation[i].forward(rc.forward_step))
        elif action in (Action.TURN_LEFT, Action.TURN_RIGHT):
            d = rc.turn if action == Action.TURN_LEFT else -rc.turn
            self._execute(i, pose, self._actuation[i].turn(d))
        elif action in (Action.LOOK_UP, Action.LOOK_DOWN):
            d = rc.tilt if action == Action.LOOK_UP else -rc.tilt
            lo, hi = math.radians(rc.min_pitch_deg), math.radians(rc.max_pitch_deg)
            self._pitches[i] = float(np.clip(self._pitches[i] + d, lo, hi))
        self._believed[i] = self._localisers[i].update(pose, self._poses[i])

    def _execute(self, i: int, pose: Pose, motion: Motion) -> bool:
        """Translate (checked against the grid), then rotate; True when an obstacle cut the translation."""
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        dx = c * motion.forward - s * motion.left
        dy = s * motion.forward + c * motion.left
        x, y, blocked = pose.x, pose.y, False
        if dx != 0.0 or dy != 0.0:
            x, y, blocked = self._move(i, pose, dx, dy)
            if blocked and self.config.noise.actuation.sliding:
                x, y = self._slide(i, Pose(x, y, pose.yaw), pose.x + dx - x, pose.y + dy - y)
        self._poses[i] = Pose(x, y, wrap_angle(pose.yaw + motion.turn))
        return blocked

    def _move(self, i: int, pose: Pose, dx: float, dy: float) -> tuple[float, float, bool]:
        """End point of a straight move by (dx, dy): the last free sub-step, and whether it was cut short."""
        length = math.hypot(dx, dy)
        n = max(1, int(math.ceil(length / SUB_STEP - 1e-9)))
        s = np.arange(1, n + 1) / n
        pts = np.stack([pose.x + s * dx, pose.y + s * dy], axis=1)
        free = self.navgrid.navigable_at(pts)
        if self.config.robots_collide and self.num_robots > 1:
            free &= self._clear_of_robots(i, pose, pts)
        blocked = np.flatnonzero(~free)
        k = n if len(blocked) == 0 else int(blocked[0])
        if k == 0:
            return pose.x, pose.y, True
        return float(pts[k - 1, 0]), float(pts[k - 1, 1]), k < n

    def _slide(self, i: int, pose: Pose, rx: float, ry: float) -> tuple[float, float]:
        """Slide along an obstacle: of the rest (rx, ry) of a blocked move, the longer free progress of
        its two axis-aligned components (walls of the grid are axis-aligned at 5 cm)."""
        best = (pose.x, pose.y)
        best_len = 0.0
        for ax, ay in ((rx, 0.0), (0.0, ry)):
            if abs(ax) + abs(ay) < 1e-9:
                continue
            x, y, _ = self._move(i, pose, ax, ay)
            moved = math.hypot(x - pose.x, y - pose.y)
            if moved > best_len + 1e-9:
                best, best_len = (x, y), moved
        return best

    def _clear_of_robots(self, i: int, pose: Pose, pts: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Sub-steps that do not bring robot i within 2 radii of another robot (moving away is allowed,
        so that robots sharing the start position can separate). Robots are moved in id order."""
        gap = 2.0 * self.config.robot.radius
        others = np.array([[p.x, p.y] for j, p in enumerate(self._poses) if j != i], dtype=np.float64)
        d_new = np.linalg.norm(pts[:, None, :] - others[None, :, :], axis=2)  # (n, R-1)
        d_old = np.linalg.norm(others - np.array([pose.x, pose.y]), axis=1)[None, :]
        bad = (d_new < gap) & (d_new < d_old - 1e-9)
        return np.asarray(~bad.any(axis=1), dtype=bool)

    # ----------------------------------------------------------- observation
    def _observe(self) -> list[Observation]:
        """This step's observations; their frames are rendered one after another as they are used
        (:mod:`conav.sim.frame_chain`)."""
        assert self._episode is not None
        self._settle()
        sc = self.config.sensor
        intr = sc.intrinsics
        cam_h = self.config.robot.camera_height
        requests = [
            FrameRequest(pose, cam_h, self._pitches[i], intr, sc.min_depth, sc.max_depth)
            for i, pose in enumerate(self._poses)
        ]
        chain = FrameChain(self.renderer, requests, self._sensors)
        self._chain = chain
        out: list[Observation] = []
        for i in range(len(requests)):
            obs = DeferredObservation.of_frame(
                functools.partial(chain.take, i),
                robot_id=i,
                step=self._step,
                pose=self._believed[i],
                camera_height=cam_h,
                camera_pitch=self._pitches[i],
                intrinsics=intr,
                target_category=self._episode.object_category,
                collided=self._collided[i],
            )
            out.append(obs)
        return out

    def _settle(self) -> None:
        """Take the frames of the last step that nobody used (their noise draws happen in any case)."""
        if self._chain is not None:
            self._chain.finish()

    def close(self) -> None:
        self._settle()
        if self._own_renderer:
            self.renderer.close()
