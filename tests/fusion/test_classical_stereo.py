"""SGBM in the T convention recovers a rendered scene's disparity inside the tele FOV and in the band right
of it that the tele image also sees."""

import numpy as np
import pytest

from app.errors import InvalidInput
from app.evaluation import evaluate_map
from app.fusion.classical_stereo import (
    SgbmConfig,
    classical_stereo,
    lr_consistency,
    num_disparities,
    right_band_px,
    stereo_region,
)
from app.geometry import TeleWideRig


def test_num_disparities_covers_the_range_in_tele_pixels():
    rig = TeleWideRig.centred((96, 192), 2.0)  # 2 tele px per wide px
    assert num_disparities(24.0, rig) == 48
    assert num_disparities(25.0, rig) == 64
    assert num_disparities(1.0, rig) == 16


def test_lr_consistency_hand_case():
    left = np.array([[np.nan, 1.0, 1.0, 3.0]], np.float32)
    right = np.array([[1.0, 1.0, 2.0, np.nan]], np.float32)
    # x=1 -> xr=0 (d_R 1, ok); x=2 -> xr=1 (1, ok); x=3 -> xr=0 (1 vs 3: 2 off)
    np.testing.assert_allclose(lr_consistency(left, right), [[np.inf, 0.0, 0.0, 2.0]])


@pytest.mark.parametrize("photometric", ["meanstd", "hist"])
def test_recovers_rendered_disparity_in_the_tele_fov(box_scene, photometric):
    s = box_scene  # the tele is 20 % darker than the wide image
    cfg = SgbmConfig(max_disparity_wide_px=24.0, photometric=photometric)
    disp, conf = classical_stereo(s.wide, s.tele, s.rig, cfg)
    tele, region = s.rig.tele_mask(), stereo_region(cfg, s.rig)
    assert np.isnan(disp[~region]).all() and np.all(conf[~region] == 0)
    matchable = tele & s.visible  # the wide pixel's match is inside the tele image and not occluded
    r = evaluate_map(disp, s.disparity, s.rig, valid=matchable)
    assert r["d1_cen"] < 5.0, r
    assert r["epe_cen"] < 0.5, r
    assert r["density_cen"] > 0.9, r
    assert np.all((conf >= 0) & (conf <= 1)) and np.all(conf[np.isnan(disp)] == 0)
    assert conf[np.isfinite(disp)].min() > 0


@pytest.mark.parametrize("zoom", [2, 3])
def test_the_band_right_of_the_fov_is_matched_where_the_tele_sees_it(zoom):
    """The background (6 px) right of the FOV is in the tele image up to 6 px beyond its edge: matched
    there, at the right disparity (at zoom 2 and 3); beyond it, nothing; with the band off, nothing outside the FOV."""
    from tests.fusion.conftest import render_scene

    s = render_scene(wide_hw=(96, 200), zoom=zoom, tele_gain=0.8, box=(0.4, 0.3, 0.6, 0.7))  # clear of the edge
    cfg = SgbmConfig(max_disparity_wide_px=24.0)
    _, y0, x1, y1 = s.rig.tele_rect
    assert right_band_px(cfg, s.rig) == 24
    disp, _ = classical_stereo(s.wide, s.tele, s.rig, cfg)
    band = np.zeros(s.rig.wide_hw, bool)
    band[y0 + 4:y1 - 4, x1:x1 + 24] = True
    seen = band & s.visible
    assert seen.sum() >= 4 * (y1 - y0 - 8)  # 5-6 columns of background
    matched = seen & np.isfinite(disp)
    assert matched.sum() > 0.8 * seen.sum()
    assert np.percentile(np.abs(disp[matched] - s.disparity[matched]), 99) < 1.0
    unseen = band & ~s.visible
    assert np.isfinite(disp[unseen]).mean() < 0.1  # a match there would lie outside the tele image
    off, _ = classical_stereo(s.wide, s.tele, s.rig, SgbmConfig(max_disparity_wide_px=24.0, match_right_band=False))
    assert np.isnan(off[~s.rig.tele_mask()]).all()
    inside = s.rig.tele_mask() & s.visible & np.isfinite(off) & np.isfinite(disp)
    assert np.median(np.abs(off[inside] - disp[inside])) < 0.1  # the band leaves the FOV's answer alone


def test_wls_option_keeps_correct_values(box_scene):
    """WLS (off by default) leaves more pixels invalid (its confidence is 0 near the borders) and smooths
    across the box's edges, so its kept values get a looser bound than plain SGBM's (6 % measured)."""
    s = box_scene
    disp, conf = classical_stereo(s.wide, s.tele, s.rig, SgbmConfig(max_disparity_wide_px=24.0, use_wls=True))
    kept = s.rig.tele_mask() & s.visible & np.isfinite(disp)
    assert kept.sum() > 0.6 * (s.rig.tele_mask() & s.visible).sum()
    r = evaluate_map(disp, s.disparity, s.rig, valid=kept)
    assert r["d1_cen"] < 10.0, r
    assert np.all(conf[np.isnan(disp)] == 0) and np.all((conf >= 0) & (conf <= 1))


def test_wrong_image_size_is_refused(box_scene):
    with pytest.raises(InvalidInput):
        classical_stereo(box_scene.wide, box_scene.tele[:-2], box_scene.rig)
