"""The compiled back-projection and voxel location compute exactly what their numpy formulation
computes: on synthetic points placed on cell, layer and grid boundaries, and on every frame of a noisy
episode, as the team map calls them."""

from __future__ import annotations

import math

import numpy as np
import pytest

import conav.mapping.projection as projection
import conav.mapping.voxels as voxels
from conav.core.config import TeamConfig, noise_preset
from conav.eval.episode import run_episode
from conav.mapping.point_kernels import back_project, count_hits, locate_points
from conav.sim.datasets.sources import load_episodes


# ------------------------------------------------------------------ the numpy formulations, by definition
def numpy_back_project(depth, pixels, dirs, c, s, cx, cy, cz):  # type: ignore[no-untyped-def]
    dv, d0, d1, d2 = depth[pixels], dirs[0, pixels], dirs[1, pixels], dirs[2, pixels]
    a, b = dv * d0, dv * d1
    return (c * a - s * b) + cx, (s * a + c * b) + cy, dv * d2 + cz


def numpy_locate(x, y, z, ox, oy, zmin, inv, rows, cols, layers, max_h):  # type: ignore[no-untyped-def]
    colf, rowf, layf = (x - ox) * inv, (y - oy) * inv, (z - zmin) * inv
    ok = (colf >= 0) & (colf < cols) & (rowf >= 0) & (rowf < rows) & (layf >= 0) & (z < max_h)
    keep = np.flatnonzero(ok)
    layer = np.minimum(layf[keep].astype(np.int64), layers - 1)
    return keep, rowf[keep].astype(np.int64) * cols + colf[keep].astype(np.int64), layer


def numpy_count_hits(hits, owner, voxels):  # type: ignore[no-untyped-def]
    h = hits[voxels]
    hits[voxels] = np.minimum(h, 254) + 1
    fresh = np.flatnonzero(h == 0)
    owner[voxels[fresh]] = fresh
    return h, fresh[owner[voxels[fresh]] == fresh]


def same(got, want) -> bool:  # type: ignore[no-untyped-def]
    return all(a.dtype == b.dtype and np.array_equal(a, b) for a, b in zip(got, want, strict=True))


# -------------------------------------------------------------------------------------------- synthetic
def test_back_projection_matches() -> None:
    rng = np.random.default_rng(7)
    depth = rng.uniform(0.0, 5.0, 76_800).astype(np.float32)
    pixels = np.flatnonzero(depth > 0.5)
    dirs = rng.normal(0, 1, (3, 76_800)).astype(np.float32)
    for yaw in (0.0, 0.3, -2.9, math.pi):
        args = (np.float32(math.cos(yaw)), np.float32(math.sin(yaw)))
        cam = (np.float32(3.17), np.float32(-1.4), np.float32(0.88))
        got = back_project(depth, pixels, dirs, *args, *cam)
        assert same(got, numpy_back_project(depth, pixels, dirs, *args, *cam))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_location_matches_on_boundaries(dtype: type) -> None:
    rng = np.random.default_rng(8)
    res, rows, cols, layers = 0.05, 480, 400, 36
    ox, oy, zmin = np.float32(-12.0), np.float32(-10.0), np.float32(-0.1)
    n = 60_000
    # on cell and layer boundaries, a hair either side of them, and outside the grid and band
    x = (ox + rng.integers(-5, cols + 5, n) * res + rng.choice([0.0, 1e-6, -1e-6, 0.02], n)).astype(dtype)
    y = (oy + rng.integers(-5, rows + 5, n) * res + rng.choice([0.0, 1e-6, -1e-6], n)).astype(dtype)
    z = (zmin + rng.integers(-3, layers + 3, n) * res + rng.choice([0.0, 1e-6, -1e-6], n)).astype(dtype)
    args = (ox, oy, zmin, np.float32(1.0 / res), rows, cols, layers, np.float32(zmin + layers * res))
    got = locate_points(x, y, z, *args)
    assert same(got, numpy_locate(x, y, z, *args))
    assert 0 < len(got[0]) < n
    assert got[2].max() == layers - 1


def test_hit_counts_match_with_duplicates_and_saturation() -> None:
    rng = np.random.default_rng(9)
    hits = rng.choice(np.array([0, 0, 0, 0, 0, 0, 1, 7, 253, 254, 255], np.uint8), 50_000)
    for _ in range(5):  # frames in a row: stale scratch from earlier frames must not matter
        # 20,000 points on 4,000 voxels of a 50,000-voxel map (5 points per voxel, most of them new)
        voxels = rng.choice(50_000, 4_000, replace=False)[rng.integers(0, 4_000, 20_000)].astype(np.int64)
        ref_hits, got_hits = hits.copy(), hits.copy()
        ref_owner, got_owner = np.zeros(50_000, np.int32), rng.integers(0, 9, 50_000).astype(np.int32)
        want = numpy_count_hits(ref_hits, ref_owner, voxels)
        got = count_hits(got_hits, got_owner, voxels)
        assert same(got, want) and np.array_equal(got_hits, ref_hits)
        assert len(got[1]) > 0
        hits = got_hits


# ------------------------------------------------------------------------- every frame of a noisy episode
def test_kernels_match_on_every_frame_of_a_noisy_episode(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {"project": 0, "locate": 0}

    def project(*args):  # type: ignore[no-untyped-def]
        out = back_project(*args)
        assert same(out, numpy_back_project(*args))
        calls["project"] += 1
        return out

    def locate(*args):  # type: ignore[no-untyped-def]
        out = locate_points(*args)
        assert same(out, numpy_locate(*args))
        calls["locate"] += 1
        return out

    monkeypatch.setattr(projection, "back_project", project)
    monkeypatch.setattr(voxels, "locate_points", locate)
    cfg = TeamConfig()
    cfg.noise = noise_preset("realistic")
    cfg.map.outlier_filter = True
    cfg.max_steps = 20
    spec, episode = load_episodes("procedural-large:100", 1, seed=0)[0]
    run_episode(spec, episode, cfg)
    assert calls["project"] >= 30 and calls["locate"] >= 30, calls
