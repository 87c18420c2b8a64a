"""Surround completion: dense output, the centre kept, and better than a constant fill on a ground plane."""

import numpy as np
import pytest

from app.evaluation import evaluate_map
from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.completion import METHODS, CompletionConfig, complete_surround
from app.geometry import TeleWideRig


@pytest.fixture(scope="module")
def ground_centre(ground_scene):
    """SGBM's centre estimate on the slanted-ground scene, with its confidence."""
    s = ground_scene
    return classical_stereo(s.wide, s.tele, s.rig, SgbmConfig(max_disparity_wide_px=24.0))


@pytest.mark.parametrize("method", METHODS)
def test_dense_in_the_surround_and_centre_kept(ground_scene, ground_centre, method):
    s = ground_scene
    centre, conf = ground_centre
    dense, dense_conf = complete_surround(s.wide, centre, conf, s.rig, CompletionConfig(method=method))
    assert dense.shape == s.rig.wide_hw and dense.dtype == np.float32
    assert np.isfinite(dense).all()
    valid = np.isfinite(centre)
    np.testing.assert_array_equal(dense[valid], centre[valid])
    np.testing.assert_array_equal(dense_conf[valid], conf[valid])
    assert np.all((dense_conf >= 0) & (dense_conf <= 1))


@pytest.mark.parametrize("method", METHODS)
def test_beats_a_constant_fill_on_a_ground_plane(ground_scene, ground_centre, method):
    s = ground_scene
    centre, conf = ground_centre
    constant = np.where(np.isfinite(centre), centre, np.nanmedian(centre))
    base = evaluate_map(constant, s.disparity, s.rig)
    dense, _ = complete_surround(s.wide, centre, conf, s.rig, CompletionConfig(method=method))
    r = evaluate_map(dense, s.disparity, s.rig)
    assert r["epe_sur"] < 0.6 * base["epe_sur"], (r, base)
    assert r["d1_sur"] < base["d1_sur"], (r, base)


def test_no_centre_values_gives_no_estimate():
    rig = TeleWideRig.centred((32, 48), 2.0)
    wide = np.zeros((32, 48, 3), np.uint8)
    dense, conf = complete_surround(wide, np.full((32, 48), np.nan, np.float32), None, rig)
    assert np.isnan(dense).all() and np.all(conf == 0)
