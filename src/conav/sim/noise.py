"""Sensor noise of the simulated RGB-D camera: depth errors as structured-light / active-stereo sensors
make them, and colour shot/read noise with a wandering auto-exposure.

Depth (``DepthNoiseConfig``), applied to the rendered z-depth in this order:

1. object edges and grazing surfaces are found on the clean depth: a pixel whose second difference
   along the image rows or columns exceeds ``edge_jump`` of its depth lies on an object edge (a plane,
   however oblique, changes depth smoothly, a discontinuity does not); one whose 3 x 3 cross
   neighbourhood spans more than ``2 tan(grazing_max_deg) z / f`` (a plane seen at that incidence
   changes depth by about ``tan(theta) z / f`` per pixel) is seen too obliquely and returns nothing;
2. axial noise, Gaussian with the model's standard deviation:
   ``kinect`` sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m (Nguyen, Izadi, Lovell 2012, "Modeling Kinect
   Sensor Noise for Improved 3D Reconstruction and Tracking", for incidence below 60 degrees);
   ``realsense`` sigma(z) = z^2 * subpixel / (focal_px * baseline) (Intel's depth RMS error formula for
   the D4xx stereo cameras, subpixel 0.08 px for a textured scene; D455 baseline 95 mm);
3. disparity quantisation: disparity f B / z is rounded to ``disparity_step_px`` (Kinect v1: 1/8 px,
   Khoshelham & Elberink 2012; D4xx: 1/32 px, Intel's subpixel-linearity white paper), so depth comes
   in steps growing with z^2;
4. invalid pixels (0): outside [min_depth, max_depth] after noise, grazing, a random ``dropout``
   fraction, and at object edges with probability ``edge_invalid``; with probability ``edge_flying``
   an edge pixel instead becomes a flying pixel, its depth drawn uniformly between the nearest and the
   farthest surface around it (the mixed returns real sensors give at depth discontinuities).

Colour (``ColourNoiseConfig``): the image is scaled by an exposure gain exp(x), x an AR(1) process
(std ``exposure_sigma``, correlation ``exposure_corr`` per frame), then gets Gaussian noise of variance
``shot * I + read^2`` (8-bit counts; the Poissonian-Gaussian model of Foi et al. 2008).

Gaussian draws come from random bytes through a 256-entry table of normal quantiles, one byte per
depth pixel and per colour value. Each model is one compiled pass over the frame
(``sim/noise_kernels.py``), and each robot's noise has its own generator seeded from the episode seed.
The stereo model adds its noise in disparity, where it arises, so depth = f B / d carries the small
second-order bias sigma^2 / z that real stereo depth has.
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from conav.core.config import ColourNoiseConfig, DepthNoiseConfig, NoiseConfig
from conav.core.types import CameraIntrinsics
from conav.sim import noise_kernels as kernels

#: stereo parameters per model: baseline (m), focal length (px, 0 = the simulated camera's fx),
#: disparity step (px)
STEREO_DEFAULTS: dict[str, tuple[float, float, float]] = {
    "kinect": (0.075, 580.0, 1.0 / 8.0),
    "realsense": (0.095, 0.0, 1.0 / 32.0),
}
#: Nguyen et al. 2012 axial noise of the Kinect: sigma = A + B (z - C)^2
KINECT_AXIAL = (0.0012, 0.0019, 0.4)


def normal_quantiles(levels: int = 256, scale: float = 1.0) -> NDArray[np.float32]:
    """``levels`` equiprobable standard-normal quantiles (the midpoints), times ``scale``."""
    nd = NormalDist()
    q = np.array([nd.inv_cdf((k + 0.5) / levels) for k in range(levels)], dtype=np.float64)
    q /= float(np.sqrt(np.mean(q**2)))  # unit variance despite the clipped tails
    return (q * scale).astype(np.float32)


_UNIT_NORMAL = normal_quantiles(256, 1.0)
_UNIT_NORMAL_FIXED = np.rint(_UNIT_NORMAL * kernels.NOISE_ONE).astype(np.int16)


def random_bytes(rng: np.random.Generator, n: int) -> NDArray[np.uint8]:
    """``n`` random bytes from ``rng``'s bit generator, as raw 64-bit words (several times faster
    than ``Generator.bytes``, and as deterministic)."""
    words = rng.bit_generator.random_raw((n + 7) // 8)
    return np.asarray(words, dtype=np.uint64).view(np.uint8)[:n]


class _WorkArrays:
    """Scratch arrays reused frame after frame: a long-running process would otherwise map fresh pages
    for every frame (what is returned is always a new array)."""

    def __init__(self) -> None:
        self._arrays: dict[str, NDArray[Any]] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: type) -> NDArray[Any]:
        a = self._arrays.get(name)
        if a is None or a.shape != shape or a.dtype != dtype:
            a = self._arrays[name] = np.empty(shape, dtype=dtype)
        return a


class DepthNoise:
    """Depth errors of one sensor model (see module docstring); ``apply`` returns a new image."""

    def __init__(
        self, config: DepthNoiseConfig, intrinsics: CameraIntrinsics, min_depth: float, max_depth: float
    ) -> None:
        if config.model not in STEREO_DEFAULTS:
            raise ValueError(f"noise.depth.model: unknown model {config.model!r}")
        self.config = config
        self.min_depth = float(min_depth)
        self.max_depth = float(max_depth)
        base, focal, step = STEREO_DEFAULTS[config.model]
        self.baseline = config.baseline_m or base
        self.focal = config.focal_px or focal or intrinsics.fx
        step = config.disparity_step_px or step
        #: z_quantised = C / rint(C / z) with C = f B / step
        self._quant = self.focal * self.baseline / step if step > 0 else 0.0
        # the neighbourhood span of a plane seen at the grazing limit (2 one-pixel steps); 0 = no limit
        limit = math.radians(config.grazing_max_deg)
        self._graze = 2.0 * math.tan(limit) / intrinsics.fx if config.grazing_max_deg < 90.0 else 0.0
        # the kernel's Gaussian table: in disparity steps (or pixels) for the stereo model, which adds
        # its noise in disparity (a constant ``subpixel``, the z^2 law in depth); unit for Kinect
        self._stereo = config.model == "realsense"
        # the kernel's scale: f B / step, or -f B where depth is not quantised
        self._scale = self._quant if self._quant > 0 else -self.focal * self.baseline
        if self._stereo:
            spread = config.subpixel * config.axial_scale * ((1.0 / step) if step > 0 else 1.0)
        else:
            spread = config.axial_scale
        self._normal = (_UNIT_NORMAL * np.float32(spread)).astype(np.float32)
        self._work = _WorkArrays()

    def sigma(self, z: NDArray[np.float32], out: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
        """Axial noise standard deviation (metres) at depth ``z`` (into ``out`` when given)."""
        c = self.config
        z = np.asarray(z, dtype=np.float32)
        if c.model == "kinect":
            a, b, z0 = KINECT_AXIAL
            s = np.subtract(z, np.float32(z0), out=out)
            s *= s
            s *= np.float32(b)
            s += np.float32(a)
        else:
            s = np.multiply(z, z, out=out)
            s *= np.float32(c.subpixel / (self.focal * self.baseline))
        if c.axial_scale != 1.0:
            s *= np.float32(c.axial_scale)
        return s

    def apply(self, depth: NDArray[np.float32], rng: np.random.Generator) -> NDArray[np.float32]:
        """The noisy depth image (a new array; ``depth`` is left as it is)."""
        c = self.config
        z = np.ascontiguousarray(depth, dtype=np.float32)
        out = np.empty_like(z)
        h, w = z.shape
        edge = self._work.get("edge", (h, w), np.bool_)
        raw = random_bytes(rng, z.size).reshape(z.shape)
        noise = self._work.get("noise", (h, w), np.float32)
        cv2.LUT(raw, self._normal, dst=noise)
        padded = self._work.get("padded", (h + 2, w + 2), np.float32)
        cv2.copyMakeBorder(z, 1, 1, 1, 1, cv2.BORDER_REPLICATE, dst=padded)
        n_edges = kernels.depth_noise(
            padded,
            noise,
            out,
            edge,
            self._stereo,
            KINECT_AXIAL,
            self._scale,
            c.edge_jump,
            self._graze,
            self.min_depth,
            self.max_depth,
        )
        flat = out.reshape(-1)
        if n_edges:
            # object edges: holes or flying pixels between the surfaces around them
            idx = np.flatnonzero(edge)
            u = rng.random(len(idx))
            flat[idx[u < c.edge_invalid]] = 0.0
            fly = idx[(u >= c.edge_invalid) & (u < c.edge_invalid + c.edge_flying)]
            if len(fly):
                near, far = kernels.edge_surfaces(z, fly)
                t = rng.random(len(fly)).astype(np.float32)
                mixed = near + t * (far - near)
                # next to a hole there is no second surface to mix with; out of range reads nothing
                ok = (near > 0) & (mixed >= self.min_depth) & (mixed <= self.max_depth)
                flat[fly] = np.where(ok, mixed, np.float32(0.0))
        if c.dropout > 0:
            k = int(rng.binomial(z.size, c.dropout))
            flat[rng.integers(0, z.size, k)] = 0.0
        return out


class ColourNoise:
    """Exposure wander plus shot and read noise of a colour camera (see module docstring)."""

    def __init__(self, config: ColourNoiseConfig, rng: np.random.Generator) -> None:
        self.config = config
        # the auto-exposure state starts from its stationary distribution
        self._log_gain = float(rng.normal(0.0, config.exposure_sigma)) if config.exposure_sigma > 0 else 0.0
        self._work = _WorkArrays()

    @property
    def gain(self) -> float:
        return math.exp(self._log_gain)

    def apply(self, rgb: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint8]:
        c = self.config
        if c.exposure_sigma > 0:
            rho = c.exposure_corr
            self._log_gain = rho * self._log_gain + math.sqrt(1.0 - rho * rho) * float(
                rng.normal(0.0, c.exposure_sigma)
            )
        img = np.ascontiguousarray(rgb, dtype=np.uint8)
        out = np.empty_like(img)
        noise = self._work.get("noise", img.shape, np.int16)
        cv2.LUT(random_bytes(rng, img.size).reshape(img.shape), _UNIT_NORMAL_FIXED, dst=noise)
        kernels.colour_noise(img.reshape(-1), noise.reshape(-1), self.gain, c.shot, c.read, out.reshape(-1))
        return out


class SensorNoise:
    """One robot's camera errors, depth and colour, with its own seeded generator."""

    def __init__(
        self,
        config: NoiseConfig,
        intrinsics: CameraIntrinsics,
        min_depth: float,
        max_depth: float,
        rng: np.random.Generator,
    ) -> None:
        self.rng = rng
        self.depth = (
            DepthNoise(config.depth, intrinsics, min_depth, max_depth)
            if config.depth.model != "none"
            else None
        )
        self.colour = ColourNoise(config.colour, rng) if config.colour.enabled else None

    @property
    def active(self) -> bool:
        return self.depth is not None or self.colour is not None

    def apply(
        self, rgb: NDArray[np.uint8], depth: NDArray[np.float32]
    ) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        if self.depth is not None:
            depth = self.depth.apply(depth, self.rng)
        if self.colour is not None:
            rgb = self.colour.apply(rgb, self.rng)
        return rgb, depth
