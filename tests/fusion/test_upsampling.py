"""Bringing a working-grid disparity back to the input size: scaled, and with its edges on the photo's."""

import numpy as np
import pytest

from app.errors import InvalidInput
from app.fusion.upsampling import UPSAMPLERS, UpsampleConfig, upsample_confidence, upsample_disparity

H, W, SCALE = 120, 400, 5
EDGE_X = 203  # the photo's edge: a near object left of it, the background right of it; not on the grid
NEAR, FAR = 40.0, 10.0  # input px


def step_scene():
    """The full-size photo and a working-grid map whose depth edge lies on a working-pixel boundary
    (x = 205 at full size), two input pixels right of the photo's."""
    rng = np.random.default_rng(0)
    grey = np.where(np.arange(W) < EDGE_X, 200.0, 60.0)[None, :] + rng.normal(0, 2, (H, W))
    wide = np.repeat(np.clip(grey, 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    work = np.full((H // SCALE, W // SCALE), FAR / SCALE, np.float32)
    work[:, :41] = NEAR / SCALE
    return wide, work


def edge_columns(d: np.ndarray) -> np.ndarray:
    """Per row, the first column whose disparity is nearer the background than the object."""
    return np.argmax(d < (NEAR + FAR) / 2, axis=1)


@pytest.mark.parametrize("method", UPSAMPLERS)
def test_every_method_answers_at_the_input_size_in_input_pixels(method):
    wide, work = step_scene()
    out = upsample_disparity(work, wide, UpsampleConfig(method=method))
    assert out.shape == (H, W) and out.dtype == np.float32
    # away from the edge (the guided filters ring a few pixels beyond it)
    assert np.allclose(out[:, :170], NEAR, atol=0.5) and np.allclose(out[:, 240:], FAR, atol=0.5)


def test_joint_upsampling_puts_the_depth_edge_on_the_photos_edge():
    wide, work = step_scene()
    jbu = upsample_disparity(work, wide, UpsampleConfig(method="jbu"))
    bilinear = upsample_disparity(work, wide, UpsampleConfig(method="bilinear"))
    assert (np.abs(edge_columns(jbu) - EDGE_X) <= 1).all()
    assert (np.abs(edge_columns(bilinear) - EDGE_X) >= 2).all()
    # no ramp across the edge: every pixel a step away from it has one side's value
    assert np.abs(jbu[:, EDGE_X + 2:EDGE_X + 8] - FAR).max() < 1.0
    assert np.abs(jbu[:, EDGE_X - 8:EDGE_X - 2] - NEAR).max() < 1.0


def test_holes_stay_holes_and_confidence_is_resized():
    wide, work = step_scene()
    work[:, 60:] = np.nan
    out = upsample_disparity(work, wide, UpsampleConfig(method="jbu"))
    assert np.isnan(out[:, 302:]).all() and np.isfinite(out[:, :298]).all()
    conf = upsample_confidence(np.full(work.shape, 0.5, np.float32), (H, W))
    assert conf.shape == (H, W) and np.allclose(conf, 0.5)


def test_a_map_larger_than_the_image_is_refused():
    wide, _ = step_scene()
    with pytest.raises(InvalidInput):
        upsample_disparity(np.zeros((H + 1, W), np.float32), wide)
    with pytest.raises(InvalidInput, match="method"):
        UpsampleConfig(method="nearest")
