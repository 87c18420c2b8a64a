"""Background planes: the background behind what stands in front of it, per band."""

import numpy as np

from app.fusion.completion import PlaneConfig, background_planes


def test_planes_recover_the_ground_behind_a_box(ground_scene):
    s = ground_scene
    centre = np.where(s.rig.tele_mask(), s.disparity, np.nan)  # exact centre: ground + box
    planes = background_planes(centre, s.rig, config=PlaneConfig(vertical="plane"))
    ground = 4.0 + 0.13 * np.arange(s.rig.wide_hw[0])  # the rendered ground, wide px per row
    err = np.abs(planes - ground[:, None])
    assert err[s.rig.surround_mask()].max() < 0.5


def test_farthest_fraction_finds_the_background_behind_a_dominant_box(box_scene):
    """The box covers ~80 % of the middle bands' valid pixels; the farthest 35 % with the behind penalty
    still give the background (6 px everywhere in the surround)."""
    s = box_scene
    centre = np.where(s.rig.tele_mask(), s.disparity, np.nan)
    cfg = PlaneConfig(n_bands=4, quantile=0.35, behind_penalty=1.0)
    planes = background_planes(centre, s.rig, config=cfg)
    assert np.abs(planes[s.rig.surround_mask()] - 6.0).max() < 0.1
