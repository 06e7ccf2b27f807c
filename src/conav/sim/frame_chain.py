"""The team's frames of one step, rendered one after another while the team loop uses the earlier ones.

The simulator begins robot 0's frame when a step ends and hands out observations whose images are read
back on first use (:class:`DeferredObservation`). Taking robot i's frame begins robot i + 1's, so the
rasteriser threads draw it while the caller detects and maps on robot i's: on the 2-core machine the GL
rasteriser and the team loop then share both cores instead of taking turns. Every frame is drawn from
the pose and pitch of its step (captured when the step ends), and each robot's sensor noise has its own
generator, so the frames, the noise and everything computed from them are the same as rendering all
frames at once.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from conav.core.types import CameraIntrinsics, Observation, Pose
from conav.sim.noise import SensorNoise
from conav.sim.render.base import PendingFrame, Renderer


@dataclass(frozen=True)
class FrameRequest:
    """What one robot's camera saw at the end of a step: where it was and how it was set."""

    pose: Pose
    camera_height: float
    pitch: float
    intrinsics: CameraIntrinsics
    min_depth: float
    max_depth: float


class DeferredObservation(Observation):
    """An :class:`Observation` whose ``rgb`` and ``depth`` come from a frame still being rendered: the
    first access waits for it. Otherwise it is an ordinary observation (a pickle of it is a plain one)."""

    _take: Callable[[], tuple[NDArray[np.uint8], NDArray[np.float32]]] | None = None
    _rgb: NDArray[np.uint8] | None = None
    _depth: NDArray[np.float32] | None = None

    @classmethod
    def of_frame(
        cls, take: Callable[[], tuple[NDArray[np.uint8], NDArray[np.float32]]], **fields: Any
    ) -> DeferredObservation:
        """An observation with every field but the images, which ``take`` gives on first use."""
        obs = cls(rgb=None, depth=None, **fields)  # type: ignore[arg-type]
        obs._take = take
        return obs

    def ready(self) -> None:
        self._resolve()

    def _resolve(self) -> None:
        if self._take is not None:
            take, self._take = self._take, None
            self._rgb, self._depth = take()

    @property
    def rgb(self) -> NDArray[np.uint8]:
        if self._rgb is None:
            self._resolve()
        assert self._rgb is not None, "a deferred observation without a frame"
        return self._rgb

    @rgb.setter
    def rgb(self, value: NDArray[np.uint8] | None) -> None:
        # the dataclass constructor sets it; a deferred observation is made with None
        self._rgb = value

    @property
    def depth(self) -> NDArray[np.float32]:
        if self._depth is None:
            self._resolve()
        assert self._depth is not None, "a deferred observation without a frame"
        return self._depth

    @depth.setter
    def depth(self, value: NDArray[np.float32] | None) -> None:
        self._depth = value

    def __reduce__(self) -> tuple[Any, ...]:
        fields = {name: getattr(self, name) for name in Observation.__dataclass_fields__}
        return (_plain_observation, (fields,))


def _plain_observation(fields: dict[str, Any]) -> Observation:
    return Observation(**fields)


class FrameChain:
    """The frames of one step, begun one at a time: robot 0's at once, robot i + 1's when robot i's is
    taken (or when a later robot's is asked for first)."""

    def __init__(self, renderer: Renderer, requests: list[FrameRequest], sensors: list[SensorNoise]) -> None:
        self._renderer = renderer
        self._requests = requests
        self._sensors = sensors
        self._in_flight: PendingFrame | None = None
        self._images: list[tuple[NDArray[np.uint8], NDArray[np.float32]] | None] = [None] * len(requests)
        self.instances: list[NDArray[np.int32] | None] = [None] * len(requests)
        self._next = 0
        self._lock = threading.Lock()
        if requests:
            self._begin_next()

    def _begin_next(self) -> None:
        req = self._requests[self._next]
        self._in_flight = self._renderer.begin(
            req.pose, req.camera_height, req.pitch, req.intrinsics, req.min_depth, req.max_depth
        )
        self._next += 1

    def take(self, robot: int) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        """Robot ``robot``'s rgb and depth (sensor noise applied). Frames are begun in robot order, one
        in flight: asking for a later robot first takes the earlier ones."""
        with self._lock:
            while self._images[robot] is None:
                # frames 0 .. next-2 are taken; frame next-1 is the one in flight
                self._take_in_flight()
        images = self._images[robot]
        assert images is not None
        return images

    def _take_in_flight(self) -> None:
        """Read back the frame in flight, begin the next robot's, then apply the sensor noise (which
        overlaps with that rasterisation)."""
        robot = self._next - 1
        assert self._in_flight is not None
        frame = self._in_flight.result()
        self._in_flight = None
        if self._next < len(self._requests):
            self._begin_next()
        rgb, depth = frame.rgb, frame.depth
        sensor = self._sensors[robot]
        if sensor.active:
            rgb, depth = sensor.apply(rgb, depth)
        self.instances[robot] = frame.instance
        self._images[robot] = (rgb, depth)

    def instance(self, robot: int) -> NDArray[np.int32]:
        """Robot ``robot``'s ground-truth instance image (takes its frame when that is still pending)."""
        self.take(robot)
        image = self.instances[robot]
        assert image is not None
        return image

    def finish(self) -> None:
        """Take every frame not taken yet (before the robots move on, or the simulator closes)."""
        for robot in range(len(self._requests)):
            self.take(robot)
