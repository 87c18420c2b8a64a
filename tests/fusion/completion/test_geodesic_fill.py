"""The geodesic fill follows the colour of the wide image."""

import dataclasses

import numpy as np

from app.fusion.completion import CompletionConfig, geodesic_fill, row_fill
from app.geometry import TeleWideRig


def test_geodesic_fill_follows_colour_not_columns():
    """Above the FOV a colour boundary leans left, so a wedge above the left region's columns has the
    right region's colour (and disparity). Copying the FOV's top row puts the left value there; the
    geodesic fill follows the colour."""
    H, W = 64, 96
    rig = TeleWideRig.centred((H, W), 2.0)
    x0, y0, _, _ = rig.tele_rect
    cols, rows = np.meshgrid(np.arange(W), np.arange(H))
    boundary = W // 2 - np.maximum(y0 - rows, 0)  # vertical in the FOV, leaning left above it
    left_region = cols < boundary
    wide = np.where(left_region[..., None], [200, 60, 40], [40, 80, 200]).astype(np.uint8)
    truth = np.where(left_region, 10.0, 30.0).astype(np.float32)
    centre = np.where(rig.tele_mask(), truth, np.nan).astype(np.float32)
    filled, _ = geodesic_fill(wide, centre, rig, config=dataclasses.replace(
        CompletionConfig().geodesic, cutoff_px=200.0, scale=1.0))
    rowed, _ = row_fill(centre, rig)
    wedge = (rows < y0) & (cols >= boundary) & (cols < W // 2) & (cols >= x0)
    assert wedge.sum() > 50
    assert np.all(truth[wedge] == 30.0)
    assert np.mean(filled[wedge] == 30.0) > 0.95
    assert np.mean(rowed[wedge] == 10.0) > 0.95  # the baseline gets the wedge wrong
