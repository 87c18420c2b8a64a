"""The real stereo reader and its fixed split, on a small folder laid out as ``../shared/realstereo`` is
(written here, so it runs on a fresh clone), and on the real folder itself where a checkout has it."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest


from app.training.realstereo import (
    SPLIT_FILE,
    load_split,
    make_split,
    read_real_scene,
    read_scene_table,
    split_scenes,
)

REAL_ROOT = Path(__file__).resolve().parents[2].parent / "shared" / "realstereo"
needs_real = pytest.mark.skipif(not (REAL_ROOT / "scenes.tsv").exists(), reason="../shared/realstereo is absent")


def test_reader_builds_the_paper_sample(fake_realstereo):
    scenes = {s.name: s for s in read_scene_table(fake_realstereo)}
    kitti = next(s for s in scenes.values() if s.kind == "kitti")
    s = read_real_scene(fake_realstereo, kitti)
    assert s.wide.shape == (96, 256, 3) and s.rig.tele_rect == (64, 24, 192, 72) and s.tele.shape == (48, 128, 3)
    right = cv2.imread(str(fake_realstereo / kitti.name / "right.png"), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(s.tele, cv2.cvtColor(right, cv2.COLOR_BGR2RGB)[24:72, 64:192])
    assert np.nanmax(s.disparity) == 12.0 and np.isnan(s.disparity[:40]).all()
    assert np.isfinite(s.disparity).sum() == 56 * len(range(0, 256, 3))
    room = read_real_scene(fake_realstereo, scenes["middlebury2003_teddy"])
    assert np.all(room.disparity == 9.0) and room.meta["group"] == "teddy" and room.meta["kind"] == "middlebury"


def test_splits_follow_the_committed_file(fake_realstereo):
    train = [s.name for s in split_scenes(fake_realstereo, "train")]
    val = [s.name for s in split_scenes(fake_realstereo, "val")]
    assert "middlebury2003_teddy" in train and "middlebury2003_cones" in val
    assert len(train) == 3 and len(val) == 2 and not set(train) & set(val)
    assert [s.name for s in split_scenes(fake_realstereo, "val", kinds=("middlebury",))] == ["middlebury2003_cones"]


def test_a_scene_in_no_split_is_refused(fake_realstereo, tmp_path):
    table = (fake_realstereo / "scenes.tsv").read_text() + "kitti2012_999999\tKITTI\t256\t96\tdisp_left.png\t256\t1\t1\t1\t0\n"
    (tmp_path / "scenes.tsv").write_text(table)
    with pytest.raises(ValueError, match="in no split"):
        split_scenes(tmp_path, "train")
    with pytest.raises(FileNotFoundError, match="realstereo"):
        read_scene_table(tmp_path / "missing")


@needs_real
def test_committed_split_is_by_scene_and_reproducible():
    split = load_split()
    assert make_split(REAL_ROOT) == split  # the file is what its documented recipe draws
    scenes = {s.name: s for s in read_scene_table(REAL_ROOT)}
    assert set(split["train"]) | set(split["val"]) == set(scenes) and not set(split["train"]) & set(split["val"])
    groups = {side: {scenes[n].group for n in names} for side, names in split.items()}
    assert not groups["train"] & groups["val"]  # Teddy and Reindeer (two sizes each) sit on one side
    val = [scenes[n] for n in split["val"]]
    assert sum(s.name.startswith("kitti2012") for s in val) == 30
    assert len({s.group for s in val if s.kind == "middlebury"}) == 4
    assert json.loads(SPLIT_FILE.read_text())["_about"]


@needs_real
def test_real_gt_reads_as_the_table_says():
    """The scene table's dmin/dmax are the GT's range: the scale divisors are applied right."""
    import csv

    with open(REAL_ROOT / "scenes.tsv", newline="") as f:
        rows = {r["scene"]: r for r in csv.DictReader(f, delimiter="\t")}
    table = {s.name: s for s in read_scene_table(REAL_ROOT)}
    for name in ("kitti2012_000001", "middlebury2003_cones", "middeval3H_Teddy", "kitti2015_000005"):
        s = read_real_scene(REAL_ROOT, table[name])
        assert np.nanmin(s.disparity) == pytest.approx(float(rows[name]["dmin"]), abs=0.01)
        assert np.nanmax(s.disparity) == pytest.approx(float(rows[name]["dmax"]), abs=0.01)
