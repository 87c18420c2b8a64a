"""The ground plane: the road continued below the tele FOV, refused where the bottom recedes."""

import numpy as np
import pytest

from app.fusion.completion import PlaneConfig, background_planes, ground_plane
from app.geometry import TeleWideRig


def _street_centre(hw=(120, 200), rect=(50, 30, 150, 90)):
    """A street in the tele FOV (rows 30-90): far structure (d = 4) down to row 70 and a level road whose
    disparity grows linearly toward the bottom (d = 4 + 0.5 (y - 70)) below it."""
    rig = TeleWideRig.from_rect(hw, rect, (rect[3] - rect[1], rect[2] - rect[0]))
    ys = np.arange(hw[0], dtype=np.float32)[:, None] * np.ones((1, hw[1]), np.float32)
    truth = np.where(ys < 70, 4.0, 4.0 + 0.5 * (ys - 70)).astype(np.float32)
    return rig, truth, np.where(rig.tele_mask(), truth, np.nan).astype(np.float32)


def test_ground_plane_continues_the_road_below_the_tele_fov():
    rig, truth, centre = _street_centre()
    # one band spans far structure and road: its plane is the dominant far one, wrong for the road
    with_ground = background_planes(centre, rig, config=PlaneConfig(n_bands=1, ground_rows=0.3))
    without = background_planes(centre, rig, config=PlaneConfig(n_bands=1, ground_rows=0.0))
    below = (slice(90, 120), slice(None))
    np.testing.assert_allclose(with_ground[below], truth[below], atol=1e-3)
    assert np.abs(without[below] - truth[below]).mean() > 3 * np.abs(with_ground[below] - truth[below]).mean() + 1


def test_ground_plane_is_refused_when_the_bottom_recedes():
    rig, truth, centre = _street_centre()
    flipped = centre[::-1].copy()  # disparity now falls toward the bottom: a ceiling, not a ground
    valid = np.isfinite(flipped)
    assert ground_plane(flipped, valid, rig, PlaneConfig(ground_rows=0.3)) is None
    assert ground_plane(centre, np.isfinite(centre), rig, PlaneConfig(ground_rows=0.0)) is None
    a, b, c = ground_plane(centre, np.isfinite(centre), rig, PlaneConfig(ground_rows=0.3, ground_slope_x=False))
    assert a == 0.0 and b == pytest.approx(0.5, abs=1e-4) and c == pytest.approx(-31.0, abs=1e-2)
