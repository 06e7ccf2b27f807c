"""The compiled free-space and outlier kernels compute exactly what their numpy formulation computes: on
synthetic frames built to hit the edge cases (holes, image borders, ranges on a cell boundary) and on
every frame of a noisy episode, as the team map calls them."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import conav.mapping.freespace as freespace
from conav.core.config import TeamConfig, noise_preset
from conav.core.geometry import MapGeometry
from conav.eval.episode import run_episode
from conav.mapping.freespace_kernels import (
    carved_cells,
    flying_pixel_mask,
    front_ghost_cells,
    nearest_range_per_cell,
    scan_histogram,
)
from conav.sim.datasets.sources import load_episodes

CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


# ------------------------------------------------------------------ the numpy formulations, by definition
def numpy_histogram(x, y, px, py, inv_res, n_r, offset, pixels, above, size):  # type: ignore[no-untyped-def]
    r = np.hypot(x - px, y - py)
    r *= inv_res
    key = r.astype(np.int32)
    np.minimum(key, n_r - 1, out=key)
    key += offset[pixels]
    np.add(key, size, out=key, where=above)
    return key, np.bincount(key, minlength=2 * size)


def numpy_ghosts(above, window, depth, share):  # type: ignore[no-untyped-def]
    behind = np.zeros_like(above)
    for k in range(1, depth + 1):
        reach = (window[:-k] >= k)[None, :]
        np.maximum(behind[:, :-k], np.where(reach, above[:, k:], 0), out=behind[:, :-k])
    return (above > 0) & (above < share * behind)


def numpy_nearest(local, x, y, px, py, span):  # type: ignore[no-untyped-def]
    nearest = np.full(span, np.inf)
    np.minimum.at(nearest, local, np.hypot(x - px, y - py))
    return nearest


def numpy_flying(d, jump):  # type: ignore[no-untyped-def]
    span = cv2.dilate(d, CROSS) - cv2.erode(d, CROSS)
    edge = (span > d * jump) & (d > 0)
    interior = (d > 0) & ~edge
    h, w = d.shape
    pad = np.pad(d, 1)
    pad_in = np.pad(interior, 1)
    supported = np.zeros((h, w), bool)
    close = np.zeros((h, w), np.uint8)
    for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        n = pad[1 + di : 1 + di + h, 1 + dj : 1 + dj + w]
        near = (n > 0) & (np.abs(n - d) <= d * jump)
        supported |= near & pad_in[1 + di : 1 + di + h, 1 + dj : 1 + dj + w]
        close += near
    return edge & ~(supported | (close >= 2))


def numpy_carve(bound, cos_a, sin_a, s, px, py, ox, oy, res, rows, cols):  # type: ignore[no-untyped-def]
    geometry = MapGeometry(origin_x=ox, origin_y=oy, resolution=res, rows=rows, cols=cols)
    bi, si = np.nonzero(s[None, :] <= bound[:, None])
    r, c = geometry.world_to_cell(px + cos_a[bi] * s[si], py + sin_a[bi] * s[si])
    inside = geometry.inside(r, c)
    return np.asarray(r[inside] * geometry.cols + c[inside], dtype=np.int64)


# -------------------------------------------------------------------------------------------- synthetic
def test_carved_cells_match_on_cell_boundaries_and_grid_edges() -> None:
    """Samples that land exactly on cell boundaries (axis-aligned bins from a pose on a boundary), bins
    whose bound falls on a sample, and samples off every side of the grid."""
    res = 0.05
    ang = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2, 0.3, 2.5, -2.0])
    s = np.arange(0.3, 3.0 + 1e-9, res)
    bound = np.array([3.0, s[17], 1.2, 0.0, 2.75, 3.0, 0.31])
    cases = [(1.0, 1.0, 0.0, 0.0, 80, 80), (0.05, 2.95, 0.0, 0.0, 60, 70), (2.0, 0.5, 0.0, 0.0, 30, 90)]
    # and a map whose origin is not a whole number of metres (as a team map centred on its start)
    cases += [(0.0337, -0.4121, -11.975, -12.025, 480, 480), (7.31, 3.3, 5.0173, 1.2, 90, 70)]
    dropped = 0
    for px, py, ox, oy, rows, cols in cases:
        args = (bound, np.cos(ang), np.sin(ang), s, px, py, ox, oy, res, rows, cols)
        got, want = carved_cells(*args), numpy_carve(*args)
        assert got.dtype == np.int64 and np.array_equal(got, want)
        assert len(want) > 0
        dropped += int(len(want) < np.count_nonzero(s[None, :] <= bound[:, None]))
    assert dropped >= 2  # samples off the grid were left out


def test_histogram_matches_on_points_at_cell_boundaries() -> None:
    rng = np.random.default_rng(3)
    n, n_r, nb = 50_000, 102, 158
    px, py, inv_res = np.float32(1.37), np.float32(-2.11), np.float32(1.0 / 0.05)
    ang = rng.uniform(-np.pi, np.pi, n)
    # ranges exactly on and a hair around the 5 cm cell boundaries, and beyond the scan's range
    cells = rng.integers(0, n_r + 20, n)
    r = cells * 0.05 + rng.choice([0.0, 1e-7, -1e-7, 0.025], n)
    x = (px + r * np.cos(ang)).astype(np.float32)
    y = (py + r * np.sin(ang)).astype(np.float32)
    offset = (np.arange(nb, dtype=np.int32) * n_r).astype(np.int32)
    pixels = rng.integers(0, nb, n).astype(np.intp)
    above = rng.random(n) < 0.4
    size = nb * n_r
    key = np.empty(n, np.int32)
    counts = np.zeros(2 * size, np.int64)
    scan_histogram(x, y, px, py, inv_res, n_r, offset, pixels, above, size, key, counts)
    ref_key, ref_counts = numpy_histogram(x, y, px, py, inv_res, n_r, offset, pixels, above, size)
    assert np.array_equal(key, ref_key)
    assert np.array_equal(counts, ref_counts)


def test_ghosts_and_nearest_ranges_match() -> None:
    rng = np.random.default_rng(4)
    above = rng.poisson(0.8, (158, 102)) * (rng.random((158, 102)) < 0.3) * rng.integers(1, 30, (158, 102))
    window = np.floor(3 * (((np.arange(102) + 0.5) * 0.05) / 4.0) ** 2).astype(np.int64)
    for share in (0.0, 0.1, 0.25, 1.0):
        got = front_ghost_cells(above, window, 3, share)
        assert np.array_equal(got, numpy_ghosts(above, window, 3, share))
    local = rng.integers(0, 400, 30_000).astype(np.int64)
    x, y = rng.normal(0, 3, 30_000), rng.normal(0, 3, 30_000)
    got = nearest_range_per_cell(local, x, y, 0.3, -0.7, 420)
    assert np.array_equal(got, numpy_nearest(local, x, y, 0.3, -0.7, 420))
    assert np.isinf(got[400:]).all()


@pytest.mark.parametrize("holes", [0.0, 0.05, 0.3])
def test_flying_pixels_match_with_holes_and_borders(holes: float) -> None:
    rng = np.random.default_rng(5)
    d = rng.uniform(0.5, 5.0, (120, 160)).astype(np.float32)
    d[:, :80] = np.float32(2.0)  # a flat surface: interior, edges only at its border and holes
    d[40:42, 100:140] = np.float32(1.0)  # a thin structure
    d[rng.random(d.shape) < holes] = 0.0
    for jump in (0.02, 0.1, 0.5):
        got = flying_pixel_mask(d, np.float32(jump))
        assert np.array_equal(got, numpy_flying(d, np.float32(jump)))
    assert numpy_flying(d, np.float32(0.1)).any(), "the frame has flying pixels to find"


# ------------------------------------------------------------------------- every frame of a noisy episode
def test_kernels_match_on_every_frame_of_a_noisy_episode(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {"hist": 0, "ghost": 0, "near": 0, "fly": 0, "carve": 0}

    def hist(x, y, px, py, inv_res, n_r, offset, pixels, above, size, key, counts):  # type: ignore[no-untyped-def]
        scan_histogram(x, y, px, py, inv_res, n_r, offset, pixels, above, size, key, counts)
        ref_key, ref_counts = numpy_histogram(x, y, px, py, inv_res, n_r, offset, pixels, above, size)
        assert np.array_equal(key, ref_key) and np.array_equal(counts, ref_counts)
        calls["hist"] += 1

    def ghost(above, window, depth, share):  # type: ignore[no-untyped-def]
        out = front_ghost_cells(above, window, depth, share)
        assert np.array_equal(out, numpy_ghosts(above, window, depth, share))
        calls["ghost"] += int(out.any())
        return out

    def near(local, x, y, px, py, span):  # type: ignore[no-untyped-def]
        out = nearest_range_per_cell(local, x, y, px, py, span)
        assert np.array_equal(out, numpy_nearest(local, x, y, px, py, span))
        calls["near"] += 1
        return out

    def carve(*args):  # type: ignore[no-untyped-def]
        out = carved_cells(*args)
        assert np.array_equal(out, numpy_carve(*args))
        calls["carve"] += int(len(out) > 0)
        return out

    def fly(d, jump):  # type: ignore[no-untyped-def]
        out = flying_pixel_mask(d, jump)
        assert np.array_equal(out, numpy_flying(d, jump))
        calls["fly"] += int(out.any())
        return out

    for name, fn in (
        ("scan_histogram", hist),
        ("front_ghost_cells", ghost),
        ("nearest_range_per_cell", near),
        ("flying_pixel_mask", fly),
        ("carved_cells", carve),
    ):
        monkeypatch.setattr(freespace, name, fn)
    cfg = TeamConfig()
    cfg.noise = noise_preset("realistic")
    cfg.map.outlier_filter = True
    cfg.max_steps = 25
    spec, episode = load_episodes("procedural:100", 1, seed=0)[0]
    run_episode(spec, episode, cfg)
    assert calls["hist"] >= 40 and calls["near"] >= 40 and calls["carve"] >= 40
    assert calls["ghost"] > 0 and calls["fly"] > 0, calls
