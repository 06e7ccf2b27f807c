from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from conav.core.config import PerceptionConfig, TeamConfig
from conav.core.errors import InputError
from conav.core.types import Observation
from conav.perception.oracle import OracleDetector, instance_category_table
from conav.perception.pixel_counts import visible_instance_counts
from conav.perception.registry import make_detector
from mapping_frames import InstanceImages, observation

TABLE = {1: "wall", 5: "chair", 7: "bed", 9: "lamp", 11: "chair"}


def scene_images() -> tuple[np.ndarray, np.ndarray]:
    inst = np.zeros((480, 640), dtype=np.int32)
    inst[:, :] = 1  # wall everywhere
    inst[100:200, 100:200] = 5  # chair, 10000 px
    inst[300:310, 300:305] = 7  # bed, 50 px
    inst[400:407, 500:507] = 11  # another chair, 49 px
    inst[20:60, 400:480] = 9  # lamp
    inst[250:260, 10:20] = 42  # id not in the table
    depth = np.full((480, 640), 2.0, dtype=np.float32)
    depth[100:120, 100:200] = 0.0  # part of the chair without depth
    return inst, depth


#: the instance images the tests' observations came from (the simulator side's role)
IMAGES = InstanceImages()


def obs_of(inst: np.ndarray, depth: np.ndarray, target: str = "chair") -> Observation:
    return IMAGES.add(observation(depth, target=target), inst)


def oracle(*args: Any, **kwargs: Any) -> OracleDetector:
    """An oracle wired to the tests' instance images."""
    return OracleDetector(*args, instance_source=IMAGES.source, **kwargs)


def test_instances_to_detections() -> None:
    inst, depth = scene_images()
    det = oracle(TABLE)
    dets = det.detect(obs_of(inst, depth))
    by_id = {d.instance_id: d for d in dets}
    assert set(by_id) == {5, 7}  # wall never, lamp not a goal, 11 too small, 42 unknown
    chair = by_id[5]
    assert chair.category == "chair" and chair.score == 1.0
    assert np.array_equal(chair.mask, (inst == 5) & (depth > 0))
    assert chair.mask.sum() == 8000
    assert by_id[7].category == "bed"


def test_report_other_adds_raw_categories_but_not_structure() -> None:
    inst, depth = scene_images()
    dets = oracle(TABLE, report_other=True).detect(obs_of(inst, depth))
    cats = sorted(d.category for d in dets)
    assert cats == ["bed", "chair", "lamp"]


def test_min_pixels_counts_only_valid_depth() -> None:
    inst, depth = scene_images()
    det = oracle(TABLE, PerceptionConfig(min_pixels=49))
    assert {d.instance_id for d in det.detect(obs_of(inst, depth))} == {5, 7, 11}
    depth[400, 500] = 0.0  # instance 11 now has 48 valid pixels
    assert {d.instance_id for d in det.detect(obs_of(inst, depth))} == {5, 7}
    det = oracle(TABLE, PerceptionConfig(min_pixels=8001))
    assert det.detect(obs_of(inst, depth)) == []


def test_set_scene_categories_and_missing_instance_image() -> None:
    inst, depth = scene_images()
    det = oracle(None)
    assert det.detect(obs_of(inst, depth)) == []
    det.set_scene_categories({9: "plant"})
    dets = det.detect(obs_of(inst, depth))
    assert [(d.instance_id, d.category) for d in dets] == [(9, "plant")]
    # an observation carries no ground truth: without the simulator's images the oracle cannot work
    with pytest.raises(InputError, match="ground-truth"):
        OracleDetector(None).detect(obs_of(inst, depth))
    assert not {"instance", "true_pose"} & set(Observation.__dataclass_fields__)


def test_instance_category_table_prefers_goal_category() -> None:
    class Inst:
        def __init__(self, id: int, category: str, goal: str | None) -> None:
            self.id, self.category, self.goal_category = id, category, goal

    table = instance_category_table([Inst(3, "armchair", "chair"), Inst(4, "lamp", None)])
    assert table == {3: "chair", 4: "lamp"}


def many_objects() -> tuple[np.ndarray, np.ndarray, dict[int, str]]:
    inst = np.zeros((480, 640), dtype=np.int32)
    table = {}
    for k in range(40):
        r, c = divmod(k, 8)
        inst[r * 90 : r * 90 + 20, c * 80 : c * 80 + 20] = k + 2
        table[k + 2] = "chair" if k % 2 else "sofa"
    return inst, np.full((480, 640), 3.0, dtype=np.float32), table


def run_frames(seed: int, cfg: PerceptionConfig, frames: int = 10) -> list[list[tuple[Any, ...]]]:
    inst, depth, table = many_objects()
    det = oracle(table, cfg)
    det.reset(np.random.default_rng(seed))
    out = []
    for _ in range(frames):
        dets = det.detect(obs_of(inst, depth))
        out.append([(d.instance_id, d.category, round(d.score, 9), int(d.mask.sum())) for d in dets])
    return out


def test_misses_are_seeded() -> None:
    cfg = PerceptionConfig(miss_rate=0.5)
    a, b = run_frames(3, cfg), run_frames(3, cfg)
    assert a == b
    assert run_frames(4, cfg) != a
    counts = [len(f) for f in a]
    assert min(counts) > 0 and max(counts) < 40  # some seen, some missed
    assert all(len(f) == 0 for f in run_frames(3, PerceptionConfig(miss_rate=1.0)))
    assert all(len(f) == 40 for f in run_frames(3, PerceptionConfig(miss_rate=0.0)))


def test_false_positives_are_seeded_and_avoid_the_target() -> None:
    inst, depth, table = many_objects()
    depth[:, :40] = 0.0
    cfg = PerceptionConfig(false_positive_rate=1.0, score_threshold=0.6, min_pixels=10)
    det = oracle(table, cfg)
    det.reset(np.random.default_rng(7))
    fps = []
    for _ in range(30):
        dets = det.detect(obs_of(inst, depth, target="chair"))
        extra = [d for d in dets if d.instance_id is None]
        assert len(extra) <= 1
        fps += extra
    assert len(fps) >= 20  # rectangles are large, so almost every frame keeps one
    chair_px = np.isin(inst, [k for k, v in table.items() if v == "chair"])
    for fp in fps:
        assert fp.category == "chair"
        assert 0.6 <= fp.score <= 1.0
        assert not (fp.mask & chair_px).any()
        assert not (fp.mask & (depth == 0)).any()
    again = run_frames(7, cfg, 5)
    assert again == run_frames(7, cfg, 5)
    none = run_frames(7, PerceptionConfig(false_positive_rate=0.0), 5)
    assert all(all(t[0] is not None for t in f) for f in none)


def test_bad_rates_rejected_and_registry() -> None:
    with pytest.raises(InputError, match="miss_rate"):
        OracleDetector(None, PerceptionConfig(miss_rate=1.5))
    det = make_detector(TeamConfig())
    assert isinstance(det, OracleDetector)


@pytest.mark.parametrize("dtype", [np.int32, np.int64, np.uint16])
def test_visible_instance_counts_equal_a_masked_bincount(dtype: type) -> None:
    """The compiled count equals its numpy formulation: ids with valid depth (> 0, NaN is not), ids
    outside [0, n) left out, on a non-contiguous view as on a whole frame."""
    rng = np.random.default_rng(11)
    inst = rng.integers(-3 if np.issubdtype(dtype, np.signedinteger) else 0, 40, (120, 160)).astype(dtype)
    depth = rng.uniform(-0.5, 5.0, (120, 160)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.05] = np.nan
    for n in (1, 12, 35, 60):
        for i, d in ((inst, depth), (inst[::2, 1::3], depth[::2, 1::3])):
            ids = i.astype(np.int64)[(d > 0) & (i.astype(np.int64) >= 0) & (i.astype(np.int64) < n)]
            want = np.bincount(ids, minlength=n)
            got = visible_instance_counts(i, d, n)
            assert got.dtype == np.int64 and np.array_equal(got, want)
