"""Navigability grid: doorways, furniture, closed solids, geodesics against analytic paths, edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conav.core.errors import InputError
from conav.sim.navigability import NavGrid
from sim_scenes import box_scene

H = 2.5


def two_rooms(door: float):
    """Rooms x in [0, 4] and [4, 8], y in [0, 4], joined by a gap of width ``door`` at y = 1.5."""
    walls = [
        ((-0.1, -0.1, 0.0), (8.1, 0.0, H), "wall"),
        ((-0.1, 4.0, 0.0), (8.1, 4.1, H), "wall"),
        ((-0.1, 0.0, 0.0), (0.0, 4.0, H), "wall"),
        ((8.0, 0.0, 0.0), (8.1, 4.0, H), "wall"),
        ((3.95, 0.0, 0.0), (4.05, 1.5, H), "wall"),
        ((3.95, 1.5 + door, 0.0), (4.05, 4.0, H), "wall"),
    ]
    return box_scene(walls, (-0.1, -0.1, 8.1, 4.1))


def tangent_around(a: tuple[float, float], c: tuple[float, float], r: float) -> float:
    """Length from point ``a`` (below-left or below-right of ``c``) along the tangent to the circle (c, r)
    and over the circle to its top point."""
    d = math.hypot(a[0] - c[0], a[1] - c[1])
    ang = math.atan2(a[1] - c[1], a[0] - c[0])
    alpha = math.acos(r / d)
    tp = ang - alpha if a[0] < c[0] else ang + alpha
    tp = math.atan2(math.sin(tp), math.cos(tp))
    return math.sqrt(d * d - r * r) + r * abs(math.pi / 2 - tp)


@pytest.fixture(scope="module")
def door_grid() -> NavGrid:
    return NavGrid.build(two_rooms(0.9))


def test_doorway_of_90cm_joins_the_rooms(door_grid: NavGrid) -> None:
    ng = door_grid
    assert ng.geometry.resolution == 0.05
    comp = ng.component_mask(1.0, 1.0)
    assert comp[ng.cell_of(7.0, 3.0)]
    assert ng.is_navigable(4.0, 1.95)  # the middle of the doorway
    assert not ng.is_navigable(4.0, 1.0)  # the wall
    assert not ng.is_navigable(4.0, 1.6)  # too close to the door jamb for radius 0.18
    assert not ng.is_navigable(0.1, 2.0)  # too close to the outer wall
    assert not ng.is_navigable(-0.5, 2.0)  # outside the house: no floor
    assert math.isfinite(ng.geodesic((1.0, 1.0), (7.0, 3.0)))


def test_gap_of_30cm_is_not_passable() -> None:
    ng = NavGrid.build(two_rooms(0.3))
    comp = ng.component_mask(1.0, 1.0)
    assert comp.any() and not comp[ng.cell_of(7.0, 3.0)]
    assert ng.geodesic((1.0, 1.0), (7.0, 3.0)) == math.inf
    assert ng.distance_to_set((1.0, 1.0), np.array([[7.0, 3.0], [6.0, 1.0]])) == math.inf


def test_furniture_blocks_and_overhead_shelves_do_not() -> None:
    boxes = [
        ((1.0, 1.0, 0.0), (1.6, 1.6, 0.45), "bed"),  # low box
        ((3.0, 1.0, 0.70), (3.8, 1.8, 0.75), "table_top"),  # floating slab under robot height
        ((1.0, 3.0, 1.20), (2.0, 3.6, 1.30), "shelf"),  # above the robot
        ((3.0, 3.0, 0.0), (4.0, 4.0, 2.0), "wardrobe"),  # closed solid taller than the robot
    ]
    ng = NavGrid.build(box_scene(boxes, (-1.0, -1.0, 6.0, 6.0)))
    assert not ng.is_navigable(1.3, 1.3)
    assert not ng.is_navigable(1.3, 1.75)  # within the robot radius of the bed
    assert ng.is_navigable(1.3, 1.9)
    assert not ng.is_navigable(3.4, 1.4)
    assert ng.is_navigable(1.5, 3.3)  # under the shelf
    # inside the wardrobe (rays start within the solid and see its bottom face from inside)
    assert not ng.is_navigable(3.5, 3.5)
    assert ng.clear is not None and not ng.clear[ng.cell_of(3.5, 3.5)]
    assert ng.is_navigable(2.5, 2.5)


def test_geodesic_around_a_wall_matches_the_analytic_path() -> None:
    ng = NavGrid.build(box_scene([((-0.05, -2.0, 0.0), (0.05, 2.0, H), "wall")], (-5.0, -5.0, 5.0, 5.0)))
    got = ng.geodesic((-1.0, 0.0), (1.0, 0.0))
    # shortest path around the wall end inflated by the robot radius; the grid may add up to a cell of
    # rasterisation on each side and half a cell of erosion margin
    lower = tangent_around((-1.0, 0.0), (-0.05, 2.0), 0.18) * 2 + 0.1
    e = 0.05
    upper = tangent_around((-1.0, 0.0), (-0.05 - e, 2.0 + e), 0.23) * 2 + 0.1 + 2 * e
    assert lower - 0.02 <= got <= upper * 1.01
    assert got > 2.0 + 2.5  # far longer than the straight line (2 m)
    assert ng.geodesic((1.0, 0.0), (-1.0, 0.0)) == pytest.approx(got, rel=0.02)
    # open space: straight line (FMM within 1 %), exact under 1 m
    assert ng.geodesic((-4.0, -4.0), (-1.0, -3.0)) == pytest.approx(math.hypot(3.0, 1.0), rel=0.01)
    assert ng.geodesic((-4.0, -4.0), (-3.5, -3.8)) == pytest.approx(math.hypot(0.5, 0.2), abs=1e-9)
    assert ng.segment_free((-4.0, -4.0), (-1.0, -3.0))
    assert not ng.segment_free((-1.0, 0.0), (1.0, 0.0))


def test_distance_to_set_never_nan(door_grid: NavGrid) -> None:
    ng = door_grid
    rng = np.random.default_rng(3)
    targets = np.array([[6.5, 3.0], [7.0, 0.8]])
    pts = np.concatenate([rng.uniform(-2.0, 10.0, (60, 2)), [[4.0, 1.0], [100.0, 100.0], [np.nan, 1.0]]])
    vals = np.array([ng.distance_to_set(p, targets) for p in pts])
    assert not np.isnan(vals).any()
    assert (vals >= 0).all()
    assert vals[-2] == math.inf and vals[-1] == math.inf
    for p, v in zip(pts[:60], vals[:60], strict=True):
        if ng.is_navigable(*p):
            assert math.isfinite(v)
            assert v >= float(np.hypot(*(targets - p).T).min()) - 1e-9
    assert ng.distance_to_set((1.0, 1.0), np.zeros((0, 2))) == math.inf
    # a point inside the wall is snapped to the nearest navigable cell (within 0.5 m)
    assert math.isfinite(ng.distance_to_set((4.0, 1.0), targets))


def test_distance_field_values_cache_and_unreachable(door_grid: NavGrid) -> None:
    ng = door_grid
    src = np.array([[1.0, 1.0]])
    f = ng.distance_field(src)
    assert f is ng.distance_field(src.copy())
    assert f.shape == ng.geometry.shape
    assert np.isinf(f[~ng.navigable]).all()
    assert np.isfinite(f[ng.component_mask(1.0, 1.0)]).all()
    r, c = ng.cell_of(3.0, 1.0)
    x, y = ng.geometry.cell_to_world(r, c)
    assert f[r, c] == pytest.approx(math.hypot(float(x) - 1.0, float(y) - 1.0), abs=0.02)
    # a mask limits the field: only the left room
    left = np.zeros(ng.geometry.shape, dtype=bool)
    left[:, : ng.cell_of(3.9, 1.0)[1]] = True
    fl = ng.distance_field(src, mask=left)
    assert np.isinf(fl[ng.cell_of(7.0, 3.0)]) and np.isfinite(fl[ng.cell_of(3.0, 3.0)])


def test_snap_sample_and_errors(door_grid: NavGrid) -> None:
    ng = door_grid
    assert ng.snap(1.0, 1.0) == (1.0, 1.0)
    s = ng.snap(4.0, 1.0)  # inside the wall, 0.25 m from free space
    assert s is not None and ng.is_navigable(*s)
    assert ng.snap(-3.0, 2.0) is None
    assert ng.snap(100.0, 100.0) is None
    comp = ng.component_mask(1.0, 1.0)
    a = [ng.sample_navigable(np.random.default_rng(5), comp) for _ in range(5)]
    b = [ng.sample_navigable(np.random.default_rng(5), comp) for _ in range(5)]
    assert a == b
    rng = np.random.default_rng(6)
    for _ in range(50):
        p = ng.sample_navigable(rng)
        assert ng.is_navigable(*p)
    with pytest.raises(InputError):
        ng.sample_navigable(rng, np.zeros(ng.geometry.shape, dtype=bool))
    with pytest.raises(InputError):
        NavGrid.build(two_rooms(0.9), cell=0.0)


def test_single_sided_sheet_walls_and_a_raised_floor() -> None:
    """Scanned meshes have walls that are zero-thickness sheets; vertical rays never hit them."""
    from conav.sim.scene import Scene

    z0 = 1.3
    floor_v = np.array([[0, 0, z0], [6, 0, z0], [6, 4, z0], [0, 4, z0]], dtype=np.float32)
    # a sheet across x = 3 from y = 0 to y = 4: the two halves are disconnected
    sheet_v = np.array([[3, 0, z0], [3, 4, z0], [3, 4, z0 + 2.5], [3, 0, z0 + 2.5]], dtype=np.float32)
    scene = Scene(
        scene_id="sheet",
        vertices=np.concatenate([floor_v, sheet_v]),
        faces=np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]], dtype=np.int32),
        face_instance=np.array([1, 1, 2, 2], dtype=np.int32),
        face_color=np.full((4, 3), 128, dtype=np.uint8),
        instances={},
        floor_z=z0,
    )
    ng = NavGrid.build(scene)
    assert ng.is_navigable(1.5, 2.0) and ng.is_navigable(4.5, 2.0)
    assert not ng.is_navigable(3.0, 2.0) and not ng.is_navigable(2.9, 2.0)
    assert ng.geodesic((1.5, 2.0), (4.5, 2.0)) == math.inf
    assert ng.geodesic((1.0, 2.0), (1.9, 2.0)) == pytest.approx(0.9, abs=1e-9)
    assert ng.geodesic((1.0, 2.0), (2.2, 2.0)) == pytest.approx(1.2, rel=0.01)
