"""Closing the tele FOV's holes (fill_centre_holes): the row's background, and in a street the nearer of
the row's and the column's backgrounds."""

import numpy as np

from app.fusion.completion import fill_centre_holes
from app.geometry import TeleWideRig


def _occluded_road(hw=(60, 160)):
    """Inside the tele FOV (rows 15-45, columns 40-120): a far backdrop (d = 5) left of column 70, a road
    at d = 20 + 0.1 (y - 15) right of it, and a hole in the road (rows 28-32, columns 74-90) that SGBM
    left beside a post at column 70 (d = 40, columns 70-73). The row's two neighbours of the hole are the
    post (40) and the road (about 21.5); the column's are the road just above and below it."""
    rig = TeleWideRig.centred(hw, zoom=2.0)
    x0, y0, x1, y1 = rig.tele_rect
    ys, xs = np.mgrid[:hw[0], :hw[1]].astype(np.float32)
    truth = np.where(xs < 70, 5.0, 20 + 0.1 * (ys - y0)).astype(np.float32)
    truth[:, 70:74] = 40.0
    centre = np.where(rig.tele_mask(), truth, np.nan).astype(np.float32)
    hole = np.zeros(hw, bool)
    hole[28:33, 74:91] = True
    centre[hole] = np.nan
    # the road right of the hole is unmatched too in the hole's rows, out to the FOV's edge, so the row's
    # farther neighbour is the backdrop left of the post
    centre[28:33, 74:x1] = np.nan
    hole[28:33, 74:x1] = True
    return rig, truth, centre, hole


def test_the_nearer_of_the_two_backgrounds_is_kept():
    rig, truth, centre, hole = _occluded_road()
    conf = np.isfinite(centre).astype(np.float32)
    rows_only, _ = fill_centre_holes(centre, conf, rig, background=True)
    both, both_conf = fill_centre_holes(centre, conf, rig, background=True, column_background=True)
    # the row has one neighbour, the post (the road beyond is unmatched): the row alone continues it
    np.testing.assert_allclose(rows_only[hole], 40.0)
    # the column's background (the road above, about 21) is farther than the row's (the post): the nearer
    # of the two, the row's, stays
    np.testing.assert_allclose(both[hole], 40.0)
    assert np.all(both_conf[hole] > 0)


def test_column_background_replaces_a_row_background_that_reaches_too_far():
    rig, truth, centre, hole = _occluded_road()
    # the post is matched only as far as column 69's backdrop: the row's farther neighbour is the backdrop
    centre[28:33, 70:74] = np.nan
    hole[28:33, 70:74] = True
    conf = np.isfinite(centre).astype(np.float32)
    rows_only, _ = fill_centre_holes(centre, conf, rig, background=True)
    both, both_conf = fill_centre_holes(centre, conf, rig, background=True, column_background=True)
    road = hole & (np.mgrid[:60, :160][1] >= 74)
    np.testing.assert_allclose(rows_only[road], 5.0)  # the backdrop, 15 px too far
    # the column's farther neighbour is the road row above the hole (row 27): within 0.5 px of the truth
    assert np.abs(both[road] - truth[road]).max() <= 0.5 + 1e-5
    # the confidence is the column source's, decayed over its distance (at most 5 rows)
    assert np.all(both_conf[road] >= np.exp(-5 / 50.0) - 1e-6) and np.all(both_conf[road] <= 1)
    # pixels that had a value keep it
    kept = np.isfinite(centre)
    np.testing.assert_array_equal(both[kept], centre[kept])
