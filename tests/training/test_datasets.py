"""Dataset readers on small files written here in each dataset's layout, the Motorcycle pair, and the
synthetic torch dataset (on the fly and from a cache)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from app.formats import write_kitti_png, write_pfm
from app.geometry import TeleWideRig, tele_to_wide_frame
from app.synth import FAMILIES, family_for_seed, split_seeds, write_cache
from app.synth.textures import TextureLibrary
from app.training import datasets

HW = (40, 64)


@pytest.fixture(autouse=True)
def builtin_textures_only(monkeypatch):
    """Synthetic samples from the built-in photos only: the same on every machine, and fast."""
    builtin = TextureLibrary.default(system=False)
    monkeypatch.setattr(TextureLibrary, "default", classmethod(lambda cls, system=True: builtin))


def _pair(seed: int = 0, hw: tuple[int, int] = HW):
    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, hw + (3,), dtype=np.uint8)
    right = rng.integers(0, 256, hw + (3,), dtype=np.uint8)
    disp = rng.uniform(1.0, 30.0, hw).astype(np.float32)
    return left, right, disp


def _write_rgb(path, rgb):
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def _assert_paper_sample(s, left, right, disp):
    """Left is the wide image; the tele is the right image's centred half-size crop at its own pixels."""
    rig = TeleWideRig.centred(HW, 2.0)
    assert s.rig.tele_rect == rig.tele_rect and s.rig.tele_hw == rig.rect_hw
    assert s.rig.tele_px_per_wide_px == 1.0
    np.testing.assert_array_equal(s.wide, left)
    x0, y0, x1, y1 = rig.tele_rect
    np.testing.assert_array_equal(s.tele, right[y0:y1, x0:x1])
    valid = np.isfinite(disp)
    np.testing.assert_array_equal(np.isfinite(s.disparity), valid)
    np.testing.assert_allclose(s.disparity[valid], disp[valid], atol=1 / 256)


def test_read_sceneflow_and_the_folder_iterator(tmp_path):
    left, right, disp = _pair()
    disp[0, :5] = np.inf  # non-finite values are invalid
    scene = ("TRAIN", "A", "0000")
    for pass_ in ("frames_cleanpass", "frames_finalpass"):
        _write_rgb(tmp_path.joinpath(pass_, *scene, "left", "0006.png"), left)
        _write_rgb(tmp_path.joinpath(pass_, *scene, "right", "0006.png"), right)
    _write_rgb(tmp_path.joinpath("frames_cleanpass", *scene, "left", "0007.png"), left)  # no disparity: skipped
    (tmp_path.joinpath("disparity", *scene, "left")).mkdir(parents=True)
    write_pfm(tmp_path.joinpath("disparity", *scene, "left", "0006.pfm"), disp)

    triplets = datasets.sceneflow_triplets(tmp_path)
    assert len(triplets) == 2 and all(t[2].name == "0006.pfm" for t in triplets)
    s = datasets.read_sceneflow(*triplets[0])
    _assert_paper_sample(s, left, right, np.where(np.isfinite(disp), disp, np.nan))
    assert s.name.startswith("sceneflow-") and s.occlusion.shape == HW
    assert len(list(datasets.iter_sceneflow(tmp_path, passes=("frames_cleanpass",)))) == 1


def test_read_kitti2015_with_sparse_gt_and_occlusion_from_noc(tmp_path):
    left, right, disp = _pair(1)
    disp[::2] = np.nan  # sparse LiDAR: no point on every other row
    noc = disp.copy()
    noc[1::4, :10] = np.nan  # some of those rows are occluded in the right view
    noc[3, :] = np.nan
    for sub, img in (("image_2", left), ("image_3", right)):
        _write_rgb(tmp_path / sub / "000007_10.png", img)
    (tmp_path / "disp_occ_0").mkdir()
    (tmp_path / "disp_noc_0").mkdir()
    write_kitti_png(tmp_path / "disp_occ_0" / "000007_10.png", disp)
    write_kitti_png(tmp_path / "disp_noc_0" / "000007_10.png", noc)

    assert datasets.kitti2015_indices(tmp_path) == [7]
    s = datasets.read_kitti2015(tmp_path, 7)
    _assert_paper_sample(s, left, right, disp)
    assert s.name == "kitti2015-000007"
    np.testing.assert_array_equal(s.occlusion, np.isfinite(disp) & ~np.isfinite(noc))
    assert [x.name for x in datasets.iter_kitti2015(tmp_path)] == ["kitti2015-000007"]


def test_kitti2015_test_split_without_gt_reads_as_all_invalid(tmp_path):
    left, right, _ = _pair(2)
    for sub, img in (("image_2", left), ("image_3", right)):
        _write_rgb(tmp_path / sub / "000000_10.png", img)
    s = datasets.read_kitti2015(tmp_path, 0)
    assert not s.valid.any() and not s.occlusion.any()


def test_read_middlebury_with_inf_as_invalid(tmp_path):
    left, right, disp = _pair(3)
    disp[5:10, 5:10] = np.inf
    scene = tmp_path / "Motorcycle-perfect"
    _write_rgb(scene / "im0.png", left)
    _write_rgb(scene / "im1.png", right)
    write_pfm(scene / "disp0.pfm", disp)
    s = datasets.read_middlebury(scene)
    _assert_paper_sample(s, left, right, np.where(np.isfinite(disp), disp, np.nan))
    assert s.name == "middlebury-Motorcycle-perfect"
    assert [x.name for x in datasets.iter_middlebury(tmp_path)] == [s.name]
    with pytest.raises(FileNotFoundError):
        datasets.read_middlebury(tmp_path)


def test_mismatched_pairs_are_refused():
    left, right, disp = _pair()
    with pytest.raises(ValueError, match="same"):
        datasets.from_stereo_pair(left, right[:, :-2], disp, "bad")
    with pytest.raises(ValueError, match="disparity"):
        datasets.from_stereo_pair(left, right, disp[:-1], "bad")


def test_motorcycle_sample_is_the_paper_layout_of_the_real_pair():
    s = datasets.motorcycle_sample()
    assert s.wide.shape == (500, 741, 3) and s.tele.shape == s.rig.tele_hw + (3,)
    assert s.rig.tele_rect == TeleWideRig.centred((500, 741), 2.0).tele_rect
    assert s.rig.tele_hw == s.rig.rect_hw == (250, 370)
    d = s.disparity[s.valid]
    assert 0.5 < s.valid.mean() <= 1.0 and d.min() > 0 and d.max() < 300
    # The real GT occludes where it must: some, but few, pixels.
    assert 0.001 < s.occlusion.mean() < 0.2


def _check_item(item, hw):
    H, W = hw
    assert item["wide"].shape == (3, H, W) and item["wide"].dtype == torch.float32
    assert item["tele_w"].shape == (3, H, W) and 0.0 <= float(item["tele_w"].min()) <= float(item["tele_w"].max()) <= 1.0
    assert item["disparity"].shape == (H, W) and item["valid"].dtype == torch.bool
    assert torch.isfinite(item["disparity"]).all()
    assert (item["disparity"][~item["valid"]] == 0).all() and (item["disparity"][item["valid"]] > 0).all()
    assert item["tele_mask"].shape == (H, W) and item["tele_mask"].dtype == torch.bool
    x0, y0, x1, y1 = item["tele_rect"].tolist()
    assert bool(item["tele_mask"][y0:y1, x0:x1].all()) and int(item["tele_mask"].sum()) == (x1 - x0) * (y1 - y0)
    assert float(item["tele_w"][:, ~item["tele_mask"]].abs().max()) == 0.0  # zero-padded outside the rect


def test_synthetic_dataset_on_the_fly_and_from_a_cache_agree(tmp_path):
    hw = (64, 200)
    live = datasets.SyntheticTeleWide("val", 3, hw)
    assert len(live) == 3
    items = [live[i] for i in range(3)]
    for item in items:
        _check_item(item, hw)
    seeds = split_seeds("val", 3)
    assert [it["name"] for it in items] == [f"{family_for_seed(seed)}-{seed}" for seed in seeds]
    assert {family_for_seed(seed) for seed in seeds} == set(FAMILIES)  # families mix by seed
    s = live.sample(0)
    expect = tele_to_wide_frame(s.tele, s.rig)
    np.testing.assert_allclose(items[0]["tele_w"].permute(1, 2, 0).numpy(), expect / 255.0, atol=1e-6)
    batch = torch.utils.data.default_collate(items[:2])
    assert batch["wide"].shape == (2, 3) + hw

    write_cache(tmp_path, "val", 2, hw=hw, progress=False)
    cached = datasets.SyntheticTeleWide("val", 5, cache_dir=tmp_path)
    assert len(cached) == 2 and cached.hw == hw
    for i in range(2):
        for key in ("wide", "tele_w", "disparity", "valid", "occlusion"):
            assert torch.equal(cached[i][key], items[i][key]), key
    assert cached.families == ("street", "indoor", "layers") and cached.zoom == 2.0
    with pytest.raises(ValueError, match="written with hw"):
        datasets.SyntheticTeleWide("val", 2, (96, 320), cache_dir=tmp_path)
    with pytest.raises(ValueError, match="written with families"):
        datasets.SyntheticTeleWide("val", 2, families=("street",), cache_dir=tmp_path)
    with pytest.raises(IndexError):
        cached[2]
