"""SGBM in the T convention recovers a rendered scene's disparity inside the tele FOV."""

import numpy as np
import pytest

from app.errors import InvalidInput
from app.evaluation import evaluate_map
from app.fusion.classical_stereo import SgbmConfig, classical_stereo, lr_consistency, num_disparities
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
    tele = s.rig.tele_mask()
    assert np.isnan(disp[~tele]).all() and np.all(conf[~tele] == 0)
    matchable = tele & s.visible  # the wide pixel's match is inside the tele image and not occluded
    r = evaluate_map(disp, s.disparity, s.rig, valid=matchable)
    assert r["d1_cen"] < 5.0, r
    assert r["epe_cen"] < 0.5, r
    assert r["density_cen"] > 0.9, r
    assert np.all((conf >= 0) & (conf <= 1)) and np.all(conf[np.isnan(disp)] == 0)
    assert conf[np.isfinite(disp)].min() > 0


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
