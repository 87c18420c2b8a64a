"""Whole synthetic samples: determinism, shapes, GT that explains the images, realistic disparities."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.geometry import TeleWideRig, tele_to_wide_frame, wide_crop_to_tele
from app.synth import FAMILIES, TeleWideSample, family_for_seed, make_sample, split_seeds

SMALL = (96, 320)
MEDIUM = (192, 640)


@pytest.fixture(scope="module")
def small_samples() -> dict[str, TeleWideSample]:
    return {f: make_sample(3, f, SMALL) for f in FAMILIES}


@pytest.fixture(scope="module")
def ideal_samples() -> dict[str, list[TeleWideSample]]:
    """Samples without camera effects, so photometric checks test geometry only."""
    return {f: [make_sample(s, f, MEDIUM, camera_effects=False) for s in (0, 1)] for f in FAMILIES}


def _warp_error(s: TeleWideSample, delta_px: float = 0.0) -> float:
    """Mean absolute RGB difference between the wide image and the W-convention tele image sampled at
    x - (d + delta_px), over non-occluded GT pixels whose match lies inside the tele rect."""
    tele_w = tele_to_wide_frame(s.tele, s.rig).astype(np.float32)
    H, W = s.rig.wide_hw
    d = np.nan_to_num(s.disparity, nan=0.0) + delta_px
    mx = (np.arange(W, dtype=np.float32)[None, :] - d).astype(np.float32)
    my = np.repeat(np.arange(H, dtype=np.float32)[:, None], W, axis=1)
    warped = cv2.remap(tele_w, mx, my, cv2.INTER_LINEAR)
    x0, y0, x1, y1 = s.rig.tele_rect
    m = s.valid & ~s.occlusion & (mx >= x0 + 1) & (mx <= x1 - 2)
    m[: y0 + 1] = m[y1 - 1:] = False
    assert m.sum() > 0.1 * H * W
    return float(np.abs(warped - s.wide.astype(np.float32)).mean(-1)[m].mean())


def test_families_are_the_three_documented_ones():
    assert FAMILIES == ("street", "indoor", "layers")


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_renders_a_well_formed_sample(small_samples, family):
    s = small_samples[family]
    assert s.name == f"{family}-3"
    assert s.wide.shape == SMALL + (3,) and s.wide.dtype == np.uint8
    assert s.tele.shape == SMALL + (3,) and s.tele.dtype == np.uint8  # same pixel count as the wide
    assert s.rig == TeleWideRig.centred(SMALL, 2.0)
    assert s.disparity.dtype == np.float32 and s.occlusion.dtype == bool
    d = s.disparity[s.valid]
    assert s.valid.mean() > 0.5 and (d > 0).all() and np.isfinite(d).all()
    assert not (s.occlusion & ~s.valid).any()
    assert s.wide.std() > 10 and s.tele.std() > 10  # textured, not blank
    assert s.meta["focal_px"] > 0 and s.meta["baseline_m"] > 0


def test_same_seed_gives_a_bit_identical_sample():
    for family in FAMILIES:
        a, b = make_sample(11, family, SMALL), make_sample(11, family, SMALL)
        for field in ("wide", "tele", "disparity", "occlusion"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert a.meta == b.meta
    c = make_sample(12, "street", SMALL)
    assert not np.array_equal(c.wide, make_sample(11, "street", SMALL).wide)


def test_camera_effects_change_the_photometry_but_not_the_scene():
    with_fx, ideal = make_sample(5, "indoor", SMALL), make_sample(5, "indoor", SMALL, camera_effects=False)
    np.testing.assert_array_equal(with_fx.disparity, ideal.disparity)
    assert np.abs(with_fx.tele.astype(int) - ideal.tele).mean() > 1.0


@pytest.mark.parametrize("family", FAMILIES)
def test_gt_disparity_explains_the_tele_image(ideal_samples, family):
    for s in ideal_samples[family]:
        right = _warp_error(s)
        assert right < 8.0, s.name
        for wrong in (-2.0, 2.0):
            assert right < 0.7 * _warp_error(s, wrong), s.name


def test_gt_holds_for_an_off_centre_tele_rect_and_a_smaller_tele_sensor():
    rect = (40, 20, 360, 116)  # 320 x 96 wide px, left of centre and low
    s = make_sample(2, "indoor", MEDIUM, tele_rect=rect, tele_hw=(144, 480), camera_effects=False)
    assert s.rig.tele_rect == rect and s.tele.shape == (144, 480, 3)
    assert _warp_error(s) < 0.7 * _warp_error(s, 2.0)


@pytest.mark.parametrize("family", ["street", "indoor"])
def test_tele_is_rendered_natively_with_more_detail_than_the_upsampled_wide_crop(ideal_samples, family):
    s = ideal_samples[family][0]
    crop = wide_crop_to_tele(s.wide, s.rig)

    def detail(img):
        return cv2.Laplacian(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32), cv2.CV_32F).var()

    assert detail(s.tele) > 1.5 * detail(crop)


def test_sky_is_invalid_and_rooms_are_dense(ideal_samples):
    street = ideal_samples["street"]
    assert any((~s.valid[: s.rig.wide_hw[0] // 3]).mean() > 0.01 for s in street)  # sky at the top
    for s in street:
        assert s.valid[-10:].all()  # the road at the bottom
    for s in ideal_samples["indoor"]:
        assert s.valid.all()


def test_disparities_scale_with_the_width_and_match_the_real_datasets():
    # Scenes of the street and indoor families do not depend on the image size, only f does.
    for family, full_w, lo, hi in (("street", 1242, 40, 250), ("indoor", 960, 40, 230)):
        maxima = []
        for seed in range(6):
            small = make_sample(seed, family, (96, 320), camera_effects=False)
            half = make_sample(seed, family, (48, 160), camera_effects=False)
            assert np.nanmax(half.disparity) == pytest.approx(np.nanmax(small.disparity) / 2, rel=0.08)
            maxima.append(float(np.nanmax(small.disparity)) * full_w / 320)
        assert lo < np.median(maxima) and max(maxima) < hi, (family, maxima)


def test_split_seeds_are_disjoint_and_deterministic():
    train, val, test = (set(split_seeds(s, 5000)) for s in ("train", "val", "test"))
    assert len(train) == len(val) == len(test) == 5000
    assert not (train & val) and not (train & test) and not (val & test)
    assert split_seeds("val", 3) == split_seeds("val", 3)
    with pytest.raises(ValueError):
        split_seeds("holdout", 3)
    assert [family_for_seed(s) for s in range(4)] == ["street", "indoor", "layers", "street"]


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="family"):
        make_sample(0, "forest", SMALL)
    with pytest.raises(ValueError, match="seed"):
        make_sample(-1, "street", SMALL)
