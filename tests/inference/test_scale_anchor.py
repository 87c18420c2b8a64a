"""Scale anchoring (app.fusion.scale): a learned stage fed the same scene at disparity scale x k answers
the same map x k, because its disparity inputs are divided by the scene's measured scale and its output
multiplied back. Runs the shipped RGBD-SHG-SIDENet and SHG-Fusion with a reference scale set."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from app.fusion.scale import MIN_SCALE_PIXELS, anchor_factor, measured_scale
from app.fusion.sparse import sample_sparse
from app.geometry import TeleWideRig
from app.inference.predictor import Predictor
from app.inference.registry import ModelRegistry
from app.training.datasets import motorcycle_sample

STORE = Path(__file__).resolve().parents[2] / "model_store"


def _anchored(name: str, reference_px: float) -> Predictor:
    pred = ModelRegistry.load(STORE).get(name)
    manifest = replace(pred.manifest, preprocessing=replace(pred.manifest.preprocessing,
                                                            scale_reference_px=reference_px))
    return Predictor(pred.net, manifest)


@pytest.fixture(scope="module")
def scene():
    s = motorcycle_sample()
    rng = np.random.default_rng(0)
    # a smooth, structured prior and sparse FOV samples of the ground truth stand in for SGBM and prop
    gt = np.where(np.isfinite(s.disparity), s.disparity, np.nanmedian(s.disparity)).astype(np.float32)
    sparse, valid = sample_sparse(np.where(s.rig.tele_mask(), gt, np.nan).astype(np.float32), s.rig)
    prior = (gt * (1 + 0.05 * rng.standard_normal(gt.shape))).astype(np.float32)
    return s, gt, sparse, valid, prior


@pytest.mark.parametrize("k", [0.05, 0.25, 4.0])
def test_the_rgbd_network_answers_a_scene_scaled_by_k_with_its_answer_scaled_by_k(scene, k):
    s, gt, sparse, valid, prior = scene
    pred = _anchored("rgbd-shg-sidenet", 8.0)
    scale = measured_scale(gt, None, s.rig)
    base = pred.side_net(s.wide, sparse, valid, prior, scale).disparity
    scaled = pred.side_net(s.wide, sparse * k, valid, prior * k, scale * k).disparity
    assert np.nanmedian(base) > 1.0
    np.testing.assert_allclose(scaled, base * k, rtol=1e-4, atol=1e-4 * k)


@pytest.mark.parametrize("k", [0.1, 3.0])
def test_the_fusion_network_answers_a_scene_scaled_by_k_with_its_answer_scaled_by_k(scene, k):
    s, gt, _, _, prior = scene
    pred = _anchored("shg-fusion", 8.0)
    scale = measured_scale(gt, None, s.rig)
    base = pred.fuse(prior, gt, s.wide, scale).disparity
    scaled = pred.fuse(prior * k, gt * k, s.wide, scale * k).disparity
    np.testing.assert_allclose(scaled, base * k, rtol=1e-4, atol=1e-4 * k)


def test_without_a_reference_the_inputs_reach_the_network_as_measured(scene):
    """A manifest with no reference (every model trained before anchoring) runs as it always did: the
    scale passed changes nothing, to the bit."""
    s, _, sparse, valid, prior = scene
    pred = ModelRegistry.load(STORE).get("rgbd-shg-sidenet")
    assert pred.manifest.preprocessing.scale_reference_px is None
    a = pred.side_net(s.wide, sparse, valid, prior).disparity
    b = pred.side_net(s.wide, sparse, valid, prior, 3.7).disparity
    assert np.array_equal(a, b)


def test_measured_scale_is_the_fov_median_and_refuses_too_few_pixels():
    rig = TeleWideRig.centred((120, 200))
    d = np.full(rig.wide_hw, np.nan, np.float32)
    d[rig.slices] = np.linspace(2.0, 4.0, d[rig.slices].size).reshape(d[rig.slices].shape)
    d[0, 0] = 500.0  # outside the FOV: not counted
    assert measured_scale(d, None, rig) == pytest.approx(3.0, abs=1e-3)
    conf = np.zeros_like(d)
    assert measured_scale(d, conf, rig) is None  # nothing confident
    sparse = np.full_like(d, np.nan)
    sparse[rig.slices][0, : MIN_SCALE_PIXELS - 1] = 1.0
    assert measured_scale(sparse, None, rig) is None
    assert anchor_factor(None, 8.0) == 1.0 and anchor_factor(4.0, None) == 1.0 and anchor_factor(4.0, 8.0) == 0.5


@pytest.mark.parametrize("k", [0.1, 5.0])
def test_the_shipped_all_kinds_network_is_anchored_as_it_ships(scene, k):
    """RGBD-SHG-SIDENet trained on every kind ships with its reference scale: no manifest is changed here."""
    from app.inference.modes import RGBD_ALLKINDS

    s, gt, sparse, valid, prior = scene
    pred = ModelRegistry.load(STORE).get(RGBD_ALLKINDS)
    assert pred.manifest.preprocessing.scale_reference_px == 6.0 and pred.manifest.preprocessing.min_scale_px is None
    scale = measured_scale(gt, None, s.rig)
    base = pred.side_net(s.wide, sparse, valid, prior, scale).disparity
    scaled = pred.side_net(s.wide, sparse * k, valid, prior * k, scale * k).disparity
    assert np.nanmedian(base) > 1.0
    np.testing.assert_allclose(scaled, base * k, rtol=1e-4, atol=1e-4 * k)
