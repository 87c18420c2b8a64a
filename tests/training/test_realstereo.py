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
    extend_split,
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
    assert extend_split(REAL_ROOT, make_split(REAL_ROOT)) == split  # the file is what its documented recipe draws
    scenes = {s.name: s for s in read_scene_table(REAL_ROOT)}
    assert set(split["train"]) | set(split["val"]) == set(scenes) and not set(split["train"]) & set(split["val"])
    groups = {side: {scenes[n].group for n in names} for side, names in split.items()}
    assert not groups["train"] & groups["val"]  # Teddy and Reindeer (two sizes each) sit on one side
    val = [scenes[n] for n in split["val"]]
    assert sum(s.name.startswith("kitti2012") for s in val) == 30
    # the four rooms of 17 December, and a quarter of the rooms and ETH3D pairs that came on 21 December
    assert {"cones", "art", "laundry", "wood"} <= {s.group for s in val if s.kind == "middlebury"}
    assert 6 <= sum(s.name.startswith(("middeval3", "middlebury2001_b", "middlebury2006_W")) for s in val) <= 12
    eth3d = [s for s in val if s.kind == "eth3d"]
    assert len(eth3d) >= 4 and {s.group for s in eth3d} < {s.group for s in scenes.values() if s.kind == "eth3d"}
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


@pytest.mark.parametrize("name, kind, group", [
    ("middeval3Q_ArtL", "middlebury", "art"), ("middlebury2005_Art_third", "middlebury", "art"),
    ("middeval3Q_PlaytableP", "middlebury", "playtable"), ("middlebury2006_Baby3_third", "middlebury", "baby"),
    ("middlebury2006_Wood2_half", "middlebury", "wood"), ("middlebury2001_barn2", "middlebury", "barn"),
    ("middeval3H_Teddy", "middlebury", "teddy"), ("eth3d_delivery_area_3s", "eth3d", "delivery_area"),
    ("eth3d_facade_1s", "eth3d", "facade"), ("kitti2012_000042", "kitti", "kitti2012_000042")])
def test_a_physical_scene_is_one_group_whatever_its_size_variant_or_camera_pair(name, kind, group):
    from app.training.realstereo import RealScene

    scene = RealScene(name, "disp_left.png", 1.0, False)
    assert (scene.kind, scene.group) == (kind, group)


def test_extend_split_keeps_the_listed_scenes_and_puts_a_new_scene_beside_its_physical_scene(fake_realstereo, tmp_path):
    table = (fake_realstereo / "scenes.tsv").read_text().splitlines()
    header = table[0].split("\t")
    rows = table[1:]

    def row(scene: str) -> str:
        values = dict(zip(header, rows[0].split("\t")))
        values["scene"] = scene
        return "\t".join(values[h] for h in header)

    added = ["middeval3Q_Cones", "eth3d_terrains_1l", "eth3d_terrains_1s", "eth3d_facade_1s"]
    (tmp_path / "scenes.tsv").write_text("\n".join(table + [row(n) for n in added]) + "\n")
    old = load_split()
    old = {k: [n for n in v if n in {r.split("\t")[0] for r in rows}] for k, v in old.items()}
    new = extend_split(tmp_path, old, val_share=0.5)
    assert set(old["train"]) <= set(new["train"]) and set(old["val"]) <= set(new["val"])
    assert "middeval3Q_Cones" in new["val"]  # cones validates, so every size of it does
    terrains = {side for side, names in new.items() for n in names if n.startswith("eth3d_terrains")}
    assert len(terrains) == 1  # one place, one side
    assert {n for names in new.values() for n in names} == {r.split("\t")[0] for r in rows} | set(added)
