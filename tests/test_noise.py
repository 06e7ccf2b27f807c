"""Sensor noise models: axial noise laws, disparity quantisation, invalid pixels, flying pixels,
colour shot/read noise and exposure, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conav.core.config import ColourNoiseConfig, DepthNoiseConfig, NoiseConfig, noise_preset
from conav.core.types import CameraIntrinsics
from conav.sim.noise import ColourNoise, DepthNoise, SensorNoise

K = CameraIntrinsics.from_hfov(640, 480, 79.0)


def wall(z: float) -> np.ndarray:
    return np.full((480, 640), z, dtype=np.float32)


def quiet(model: str, **kw) -> DepthNoiseConfig:
    """A depth model without invalid pixels (to look at the axial noise alone)."""
    base = dict(model=model, dropout=0.0, grazing_max_deg=90.0, edge_invalid=0.0, edge_flying=0.0)
    base.update(kw)
    return DepthNoiseConfig(**base)


def test_realsense_rms_follows_intels_formula() -> None:
    dn = DepthNoise(quiet("realsense", disparity_step_px=-1.0), K, 0.1, 20.0)
    rng = np.random.default_rng(0)
    for z in (1.0, 2.5, 4.0):
        expected = z * z * 0.08 / (K.fx * 0.095)
        assert float(dn.sigma(np.float32(z))) == pytest.approx(expected, rel=1e-5)
        out = dn.apply(wall(z), rng)
        assert np.all(out > 0)
        # noise is Gaussian in disparity, so depth = fB / d is biased by sigma^2 / z (second order);
        # the tolerance is 5 standard errors of the mean over the 307,200 pixels
        mean = float(out.astype(np.float64).mean())
        assert mean == pytest.approx(z + expected**2 / z, abs=5 * expected / math.sqrt(out.size))
        assert float(out.std()) == pytest.approx(expected, rel=0.05)
    # quadratic in range: 4 times the error at twice the distance
    assert float(dn.sigma(np.float32(4.0)) / dn.sigma(np.float32(2.0))) == pytest.approx(4.0, rel=1e-5)


def test_kinect_axial_noise_is_nguyens_model() -> None:
    dn = DepthNoise(quiet("kinect", disparity_step_px=-1.0), K, 0.1, 20.0)
    for z in (0.8, 2.0, 3.5):
        assert float(dn.sigma(np.float32(z))) == pytest.approx(0.0012 + 0.0019 * (z - 0.4) ** 2, rel=1e-5)
    out = dn.apply(wall(3.0), np.random.default_rng(1))
    assert float(out.std()) == pytest.approx(0.0012 + 0.0019 * 2.6**2, rel=0.05)


def test_disparity_quantisation_steps_grow_with_range() -> None:
    dn = DepthNoise(quiet("realsense", axial_scale=0.0), K, 0.1, 20.0)
    fb = K.fx * 0.095
    z = np.broadcast_to(np.linspace(1.0, 5.0, 640, dtype=np.float32), (480, 640)).copy()
    out = dn.apply(z.copy(), np.random.default_rng(0))
    disparity = fb / out[out > 0]
    levels = disparity * 32.0
    assert np.allclose(levels, np.rint(levels), atol=1e-2)  # whole 1/32 px disparity steps
    assert float(np.abs(out - z).max()) <= 5.0**2 / (fb * 32.0) / 2 * 1.01 + 1e-6
    # the steps grow as z^2: at 1.25 m the error stays below half a 1.25 m step, at 5 m steps are 2 cm
    assert float(np.abs(out - z)[:, :40].max()) <= 1.25**2 / (fb * 32.0) / 2 * 1.01 + 1e-6
    far = np.unique(out[:, -40:])
    assert np.diff(far).mean() == pytest.approx(4.9**2 / (fb * 32.0), rel=0.05)


def test_range_limits_and_dropout() -> None:
    dn = DepthNoise(quiet("realsense", dropout=0.02), K, 0.5, 5.0)
    z = wall(3.0)
    z[:, :100] = 6.0  # beyond the range
    z[:, 100:120] = 0.0  # nothing there
    out = dn.apply(z, np.random.default_rng(3))
    assert np.all(out[:, :120] == 0)
    body = out[5:-5, 130:-5]
    assert 0.01 < float(np.mean(body == 0)) < 0.03


def test_grazing_floor_far_away_returns_nothing() -> None:
    # a level camera 0.88 m above an infinite floor: rows below the horizon see floor at z = h f / (v - cy)
    h = 0.88
    v = np.arange(480, dtype=np.float64)[:, None] - K.cy
    with np.errstate(divide="ignore"):
        z = np.where(v > 0, h * K.fy / v, 0.0) * np.ones((1, 640))
    z = np.where(z < 30.0, z, 0.0).astype(np.float32)
    dn = DepthNoise(
        quiet("realsense", grazing_max_deg=80.0, axial_scale=0.0, disparity_step_px=-1.0), K, 0.1, 30.0
    )
    out = dn.apply(z.copy(), np.random.default_rng(0))
    dist = np.hypot(z, h)  # distance from the camera: incidence angle acos(h / dist)
    near = (z > 1.0) & (z < 3.0)
    far = (z > 7.0) & (z < 25.0)
    assert float(np.mean(out[near] > 0)) > 0.99
    assert float(np.mean(out[far] > 0)) < 0.02
    assert math.degrees(math.acos(h / 5.2)) == pytest.approx(80.0, abs=0.5)  # the limit lies near 5 m
    assert np.all(dist[(out > 0) & (z < 25.0)] < 6.5)


def test_edges_get_holes_and_flying_pixels() -> None:
    z = wall(3.0)
    z[200:280, 250:390] = 1.5  # a box in front of the wall
    dn = DepthNoise(
        quiet("realsense", edge_invalid=0.4, edge_flying=0.4, axial_scale=0.0, disparity_step_px=-1.0),
        K,
        0.1,
        10.0,
    )
    out = dn.apply(z.copy(), np.random.default_rng(5))
    border = np.zeros(z.shape, dtype=bool)
    border[199:281, 249:391] = True
    border[201:279, 251:389] = False
    assert np.all(out[~border] == z[~border])  # off the edges nothing changes
    edge_vals = out[border]
    holes = np.mean(edge_vals == 0)
    flying = np.mean((edge_vals > 1.51) & (edge_vals < 2.99))
    assert 0.25 < holes < 0.55 and 0.25 < flying < 0.55


def test_same_seed_same_noise() -> None:
    cfg = noise_preset("realistic")
    z = wall(2.0)
    z[100:200, 100:200] = 1.0
    rgb = np.full((480, 640, 3), 120, dtype=np.uint8)
    a = SensorNoise(cfg, K, 0.5, 5.0, np.random.default_rng([7, 3, 0]))
    b = SensorNoise(cfg, K, 0.5, 5.0, np.random.default_rng([7, 3, 0]))
    c = SensorNoise(cfg, K, 0.5, 5.0, np.random.default_rng([8, 3, 0]))
    for _ in range(2):
        ra, da = a.apply(rgb.copy(), z.copy())
        rb, db = b.apply(rgb.copy(), z.copy())
        rc, dc = c.apply(rgb.copy(), z.copy())
        assert np.array_equal(da, db) and np.array_equal(ra, rb)
        assert not np.array_equal(da, dc) and not np.array_equal(ra, rc)
    assert not SensorNoise(NoiseConfig(), K, 0.5, 5.0, np.random.default_rng(0)).active


def test_colour_shot_and_read_noise() -> None:
    cfg = ColourNoiseConfig(enabled=True, shot=0.5, read=2.0, exposure_sigma=0.0)
    cn = ColourNoise(cfg, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for level in (20, 100, 200):
        img = np.full((480, 640, 3), level, dtype=np.uint8)
        out = cn.apply(img, rng).astype(np.float64)
        assert out.mean() == pytest.approx(level, abs=0.3)
        assert out.std() == pytest.approx(math.sqrt(0.5 * level + 4.0), rel=0.06)
    black = cn.apply(np.zeros((100, 100, 3), np.uint8), rng)
    assert black.min() == 0 and black.max() > 0  # saturates, never wraps


def test_exposure_wanders_slowly_around_one() -> None:
    cfg = ColourNoiseConfig(enabled=True, shot=0.0, read=0.0, exposure_sigma=0.1, exposure_corr=0.9)
    cn = ColourNoise(cfg, np.random.default_rng(0))
    rng = np.random.default_rng(2)
    img = np.full((8, 8, 3), 100, dtype=np.uint8)
    gains = []
    for _ in range(2000):
        out = cn.apply(img, rng)
        gains.append(cn.gain)
        assert int(out[0, 0, 0]) == int(np.clip(np.rint(100 * cn.gain), 0, 255))
    lg = np.log(gains)
    assert abs(lg.mean()) < 0.03 and lg.std() == pytest.approx(0.1, rel=0.15)
    assert np.corrcoef(lg[:-1], lg[1:])[0, 1] == pytest.approx(0.9, abs=0.05)
