"""Frames rendered while the team loop works (sim/frame_chain.py): the simulator's deferred observations
are the frames an eager render gives, whatever order they are used in, used or not, with sensor noise,
pickled or copied; the GL renderer's frames begun back to back are each their own."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from conav.core.config import TeamConfig, noise_preset
from conav.core.types import Action, Observation, Pose
from conav.sim.datasets.sources import load_episodes
from conav.sim.env import MultiRobotSim
from conav.sim.frame_chain import DeferredObservation
from conav.sim.navigability import NavGrid
from conav.sim.render.factory import make_renderer
from conav.sim.render.gl import GLRenderer, gl_available
from conav.sim.scenes.specs import load_scene

F, L, R = Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT
ACTIONS = [[F, L, R], [L, F, F], [F, F, L], [R, F, F]]


@pytest.fixture(scope="module")
def house():
    spec, episode = load_episodes("procedural:3", 1, seed=0)[0]
    scene = load_scene(spec)
    renderer = make_renderer(scene, threads=1)
    navgrid = NavGrid.build(scene, renderer=renderer)
    yield scene, renderer, navgrid, episode
    renderer.close()


def config(noisy: bool) -> TeamConfig:
    cfg = TeamConfig()
    cfg.sensor.width, cfg.sensor.height = 160, 120
    if noisy:
        cfg.noise = noise_preset("realistic")
    return cfg


def frames(sim: MultiRobotSim, obs: list[Observation], order: list[int]) -> list[tuple[np.ndarray, ...]]:
    """Each robot's (rgb, depth, instance), used in ``order``."""
    out: dict[int, tuple[np.ndarray, ...]] = {}
    for i in order:
        out[i] = (obs[i].rgb.copy(), obs[i].depth.copy(), sim.instance_image(obs[i]).copy())
    return [out[i] for i in range(len(obs))]


def run(
    house, noisy: bool, order: list[int], skip_step: int | None = None
) -> list[list[tuple[np.ndarray, ...]]]:
    scene, renderer, navgrid, episode = house
    sim = MultiRobotSim(scene, config(noisy), renderer=renderer, navgrid=navgrid)
    obs = sim.reset(episode, 3, seed=7)
    assert all(isinstance(o, DeferredObservation) for o in obs)
    seen = []
    for step, actions in enumerate(ACTIONS):
        if step != skip_step:
            seen.append(frames(sim, obs, order))
        obs = sim.step(actions)
    seen.append(frames(sim, obs, order))
    sim.close()
    return seen


def same(a: list[list[tuple[np.ndarray, ...]]], b: list[list[tuple[np.ndarray, ...]]]) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(x, y)
        for sa, sb in zip(a, b, strict=True)
        for fa, fb in zip(sa, sb, strict=True)
        for x, y in zip(fa, fb, strict=True)
    )


def test_deferred_frames_are_the_eager_renders(house) -> None:
    scene, renderer, navgrid, episode = house
    cfg = config(noisy=False)
    sim = MultiRobotSim(scene, cfg, renderer=renderer, navgrid=navgrid)
    obs = sim.reset(episode, 3, seed=7)
    obs = sim.step(ACTIONS[0])
    got = frames(sim, obs, [2, 0, 1])
    sc = cfg.sensor
    for i, (pose, pitch) in enumerate(zip(sim.true_poses, sim.pitches, strict=True)):
        want = renderer.render(
            pose, cfg.robot.camera_height, pitch, sc.intrinsics, sc.min_depth, sc.max_depth
        )
        assert np.array_equal(got[i][0], want.rgb) and np.array_equal(got[i][1], want.depth)
        assert np.array_equal(got[i][2], want.instance)
    assert any((g[2] > 0).any() for g in got), "the frames should show some objects"
    sim.close()


@pytest.mark.parametrize("noisy", [False, True])
def test_order_of_use_changes_no_frame(house, noisy: bool) -> None:
    in_order = run(house, noisy, [0, 1, 2])
    assert same(in_order, run(house, noisy, [2, 0, 1]))
    assert same(in_order, run(house, noisy, [1, 2, 0]))


def test_frames_nobody_used_still_draw_their_noise(house) -> None:
    """A step whose frames are never looked at takes them anyway (the noise generators stay in step)."""
    everything = run(house, True, [0, 1, 2])
    skipped = run(house, True, [0, 1, 2], skip_step=1)
    assert same(everything[:1] + everything[2:], skipped)
    # and the noise is there at all: the noisy frames differ from clean ones
    assert not same(everything, run(house, False, [0, 1, 2]))


def test_a_deferred_observation_pickles_and_copies_as_a_plain_one(house) -> None:
    scene, renderer, navgrid, episode = house
    sim = MultiRobotSim(scene, config(noisy=False), renderer=renderer, navgrid=navgrid)
    obs = sim.reset(episode, 2, seed=7)[1]
    back = pickle.loads(pickle.dumps(obs))
    assert type(back) is Observation
    assert np.array_equal(back.rgb, obs.rgb) and np.array_equal(back.depth, obs.depth)
    assert back.pose == obs.pose and back.step == obs.step
    moved = dataclasses.replace(obs, collided=True)
    assert moved.collided and np.array_equal(moved.depth, obs.depth)
    sim.close()


@pytest.mark.skipif(not gl_available(), reason="no headless GL context")
def test_gl_frames_begun_back_to_back_are_each_their_own(house) -> None:
    scene, _, _, episode = house
    intr = config(noisy=False).sensor.intrinsics
    gl = GLRenderer(scene, threads=1)
    try:
        x, y = episode.start_position[0], episode.start_position[1]
        poses = [Pose(x, y, episode.start_yaw + k * 1.3) for k in range(3)]
        eager = [gl.render(p, 0.88, 0.0, intr) for p in poses]
        pending = [gl.begin(p, 0.88, 0.0, intr) for p in poses]  # each begin reads the last one back
        for want, frame in zip(eager, pending, strict=True):
            got = frame.result()
            assert np.array_equal(got.rgb, want.rgb) and np.array_equal(got.depth, want.depth)
            assert np.array_equal(got.instance, want.instance)
        assert not np.array_equal(eager[0].depth, eager[1].depth)
        assert pending[0].result() is pending[0].result()
    finally:
        gl.close()
