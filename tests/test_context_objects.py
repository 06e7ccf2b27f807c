"""Objects other than the goal categories reach the team's category layer, at a bounded cost, and the
semantic planner's evidence (co-occurrence, room recognition) works on maps the real pipeline built."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest

from conav.core.config import MapConfig, PerceptionConfig, TeamConfig
from conav.core.geometry import MapGeometry
from conav.core.interfaces import Frontier, MapSnapshot
from conav.core.types import Detection, Pose
from conav.mapping.team_map import TeamMap
from conav.perception.oracle import OracleDetector, instance_category_table
from conav.perception.registry import make_detector
from conav.planning.semantic import PriorRelatedness, frontier_evidence
from conav.planning.semantic_rooms import room_evidence, unexplored_fraction, unexplored_fractions
from mapping_frames import K_DEFAULT, Box, InstanceImages, Room, observation, render

PITCH = -math.radians(30)


def test_team_map_adds_context_categories_in_order_up_to_the_cap() -> None:
    room = Room(boxes=[Box((1.0, -0.5, 0.0), (1.6, 0.5, 0.8), 5, (200, 0, 0))])
    depth, rgb, inst = render(room, Pose(0.0, 0.0, 0.0), PITCH)
    obs = observation(depth, rgb, pitch=PITCH, target="bed")
    mask = inst == 5
    geo = MapGeometry.centred(0.0, 0.0, 12.0, 0.05)
    tm = TeamMap(geo, MapConfig(), 1, max_categories=8)
    n_goal = len(tm.categories)
    tm.update(obs, [Detection(mask, "nightstand", 1.0, 5)], "bed")
    assert tm.categories[n_goal] == "nightstand"
    k = tm.categories.index("nightstand")
    xs, ys = geo.cell_to_world(*np.nonzero(tm.category == k))
    assert len(xs) > 20 and xs.min() >= 0.95 and xs.max() <= 1.65
    tm.update(obs, [Detection(mask, "nightstand", 1.0, 5), Detection(mask, "sink", 1.0, 5)], "bed")
    assert tm.categories[n_goal:] == ("nightstand", "sink")  # no duplicate, order of first detection
    for name in ("a", "b", "c"):
        tm.update(obs, [Detection(mask, name, 1.0, 5)], "bed")
    assert len(tm.categories) == 8 and "c" not in tm.categories  # the cap holds
    assert tm.snapshot().categories == tm.categories
    with pytest.raises(ValueError, match="max_categories"):
        TeamMap(geo, MapConfig(), 1, max_categories=300)


def test_oracle_reports_the_largest_context_objects_only() -> None:
    inst = np.ones((480, 640), dtype=np.int32)
    table = {1: "wall", 2: "bed", 3: "lamp", 4: "rug", 5: "sink", 6: "chair"}
    inst[0:100, 0:100] = 3  # lamp 10000 px
    inst[200:230, 0:100] = 4  # rug 3000 px
    inst[300:310, 0:100] = 5  # sink 1000 px
    inst[400:405, 0:20] = 2  # bed 100 px: goal objects are always reported
    inst[400:410, 300:400] = 6  # chair
    depth = np.full((480, 640), 2.0, dtype=np.float32)
    images = InstanceImages()
    obs = images.add(observation(depth, target="bed"), inst)
    oracle = OracleDetector(table, report_other=True, max_other=2, instance_source=images.source)
    names = {d.category for d in oracle.detect(obs)}
    assert names == {"bed", "chair", "lamp", "rug"}
    names = {
        d.category
        for d in OracleDetector(table, report_other=True, instance_source=images.source).detect(obs)
    }
    assert names == {"bed", "chair", "lamp", "rug", "sink"}
    # the registered oracle reports context objects by default, and not with context_objects = 0
    cfg = TeamConfig()
    det = make_detector(cfg)
    det.set_scene_categories(table)  # type: ignore[attr-defined]
    det.set_instance_source(images.source)  # type: ignore[attr-defined]
    assert {d.category for d in det.detect(obs)} >= {"lamp", "sink"}
    cfg = dataclasses.replace(cfg, perception=PerceptionConfig(context_objects=0))
    det = make_detector(cfg)
    det.set_scene_categories(table)  # type: ignore[attr-defined]
    det.set_instance_source(images.source)  # type: ignore[attr-defined]
    assert {d.category for d in det.detect(obs)} == {"bed", "chair"}


def test_room_evidence_recognises_rooms_and_argues_both_ways() -> None:
    bedroom, kind = room_evidence("bed", [("nightstand", 1.0), ("wardrobe", 0.5)])
    assert kind == "bedroom" and bedroom > 0.5
    kitchen, kind = room_evidence("bed", [("stove", 1.0), ("counter", 1.0)])
    assert kind == "kitchen" and kitchen < -0.5  # a log ratio: "rarely there" argues as strongly
    toilet, kind = room_evidence("toilet", [("bathtub", 0.8)])
    assert kind == "bathroom" and toilet > 0.5
    assert room_evidence("bed", []) == (0.0, None)
    assert room_evidence("bed", [("mystery box", 1.0)]) == (0.0, None)
    weak, _ = room_evidence("bed", [("nightstand", 0.2)])
    assert 0 < weak < bedroom


def _frontier(cells: list[tuple[int, int]], fid: int = 0) -> Frontier:
    c = np.asarray(cells, dtype=np.int64)
    t = (int(c[len(c) // 2, 0]), int(c[len(c) // 2, 1]))
    return Frontier(fid, c, len(c), (float(c[:, 0].mean()), float(c[:, 1].mean())), t, (0.0, 0.0))


def test_unexplored_fraction_prefers_open_unknown_to_pockets() -> None:
    geo = MapGeometry(0.0, 0.0, 0.05, 200, 200)
    explored = np.ones(geo.shape, dtype=bool)
    explored[:, 120:] = False  # a large unknown region right of column 120
    explored[50:54, 30:34] = False  # a pocket (behind furniture)
    obstacle = np.zeros(geo.shape, dtype=bool)
    snap = MapSnapshot(
        geo, obstacle, explored, explored.copy(), np.zeros((*geo.shape, 3), np.uint8),
        np.full(geo.shape, -1, np.int16), (), known_bbox=(0, 200, 0, 200),
    )  # fmt: skip
    open_side = _frontier([(r, 119) for r in range(90, 110)])
    pocket = _frontier([(49, c) for c in range(30, 34)])
    g = unexplored_fraction(snap, [open_side, pocket], 2.5)
    assert g[0] > 0.3 and g[1] < 0.02
    obstacle[:, 121] = True  # a mapped wall right behind the frontier: little to gain
    assert unexplored_fraction(snap, [open_side], 2.5)[0] < 0.05


def _reference_fraction(snap: MapSnapshot, f: Frontier, r: int) -> float:
    """The fraction by its definition: label the disk's unknown cells (4-connected), keep the
    components 8-adjacent to a frontier cell, count their cells."""
    from scipy import ndimage

    tr, tc = f.target_cell
    yy, xx = np.mgrid[: snap.explored.shape[0], : snap.explored.shape[1]]
    disk = (yy - tr) ** 2 + (xx - tc) ** 2 <= r * r
    square = (np.abs(yy - tr) <= r) & (np.abs(xx - tc) <= r)
    labels, _ = ndimage.label(~snap.explored & ~snap.obstacle & disk)
    mark = np.zeros_like(disk)
    for cr, cc in f.cells:
        if square[cr, cc]:
            mark[max(0, cr - 1) : cr + 2, max(0, cc - 1) : cc + 2] = True
    touching = np.unique(labels[mark & (labels > 0)])
    full_disk = (np.mgrid[-r : r + 1, -r : r + 1] ** 2).sum(0) <= r * r
    return float(np.isin(labels, touching).sum()) / float(full_disk.sum())


def test_unexplored_fractions_match_their_definition_at_every_radius() -> None:
    """Random maps with walls that a small disk cuts but a large one joins, frontiers near the map's
    edge: the flood fills at several radii give what labelling each disk gives."""
    rng = np.random.default_rng(7)
    geo = MapGeometry(0.0, 0.0, 0.05, 90, 110)
    for trial in range(6):
        explored = rng.random(geo.shape) < 0.35
        obstacle = (rng.random(geo.shape) < 0.25) & ~explored
        snap = MapSnapshot(
            geo, obstacle, explored, explored.copy(), np.zeros((*geo.shape, 3), np.uint8),
            np.full(geo.shape, -1, np.int16), (), known_bbox=(0, 90, 0, 110),
        )  # fmt: skip
        starts = [(45, 55), (2, 3), (88, 100)]
        frontiers = [
            _frontier([(min(89, r0 + i), min(109, c0 + (i * (trial + 1)) % 7)) for i in range(9)], k)
            for k, (r0, c0) in enumerate(starts)
        ]
        radii = (0.3, 0.6, 1.5)
        got = unexplored_fractions(snap, frontiers, radii)
        for radius, row in zip(radii, got, strict=True):
            r = max(1, round(radius / 0.05))
            want = [_reference_fraction(snap, f, r) for f in frontiers]
            assert row == pytest.approx(want, abs=1e-12)
            assert row == pytest.approx(unexplored_fraction(snap, frontiers, radius), abs=0)
        assert any(v > 0 for row in got for v in row)


@cache
def _bedroom_maps() -> tuple[MapSnapshot, MapSnapshot, tuple[float, float, float, float], object]:
    """Team maps of a bedroom of procedural:3 seen from its centre, with and without context objects."""
    from conav.sim.houses.procedural import generate_house
    from conav.sim.render.factory import make_renderer

    scene = generate_house(3)
    room = next(r for r in scene.rooms if r.kind == "bedroom")
    x0, y0, x1, y1 = room.rect
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    table = instance_category_table(scene.instances.values())
    out = []
    renderer = make_renderer(scene)
    try:
        for n in (8, 0):
            geo = MapGeometry.centred(cx, cy, 24.0, 0.05)
            tm = TeamMap(geo, MapConfig(), 1, floor_z=scene.floor_z)
            images = InstanceImages()
            det = OracleDetector(table, report_other=n > 0, max_other=n, instance_source=images.source)
            for k in range(12):
                pose = Pose(cx, cy, k * math.pi / 6)
                res = renderer.render(pose, 0.88, PITCH, K_DEFAULT)
                obs = observation(res.depth, res.rgb, pose=pose, pitch=PITCH, target="bed")
                images.add(obs, res.instance)
                tm.update(obs, det.detect(obs), "bed")
            out.append(tm.snapshot())
    finally:
        renderer.close()
    stands = [i for i in scene.instances.values() if i.category == "nightstand" and i.room == room.name]
    nightstand = stands[0]
    return out[0], out[1], room.rect, nightstand


def test_semantic_evidence_on_a_map_the_pipeline_built() -> None:
    with_ctx, without, _, nightstand = _bedroom_maps()
    assert {"nightstand", "wardrobe"} & set(with_ctx.categories)
    assert set(without.categories) <= {"chair", "bed", "plant", "toilet", "tv_monitor", "sofa"}
    geo = with_ctx.geometry
    # the nightstand's cells are where the nightstand stands
    k = with_ctx.categories.index("nightstand")
    xs, ys = geo.cell_to_world(*np.nonzero(with_ctx.category == k))
    lo, hi = nightstand.bbox_min, nightstand.bbox_max  # type: ignore[attr-defined]
    assert len(xs) > 10 and xs.min() >= lo[0] - 0.1 and xs.max() <= hi[0] + 0.1
    # a frontier next to the nightstand, with the bed itself taken off the map: only context is left
    r, c = geo.world_to_cell((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2)
    f = _frontier([(int(r) + d, int(c) + 12) for d in range(-3, 4)])
    results = []
    for snap in (with_ctx, without):
        cat = snap.category.copy()
        if "bed" in snap.categories:
            cat[cat == snap.categories.index("bed")] = -1
        snap = dataclasses.replace(snap, category=cat)
        strengths: list[list[tuple[str, float]]] = []
        ev, seen = frontier_evidence(snap, [f], "bed", PriorRelatedness(), 2.0, strengths)
        results.append((float(ev[0]), room_evidence("bed", strengths[0]), seen[0]))
    (ev_ctx, (room_ctx, kind), seen_ctx), (ev_none, (room_none, _), _) = results
    assert "nightstand" in seen_ctx and ev_ctx > 0.3
    assert kind == "bedroom" and room_ctx > 0.3
    assert ev_none < 0.2 and room_none == 0.0
