"""Street sides and the hidden strip: a street's walls and road continued beside and into the tele FOV."""

import dataclasses

import numpy as np

from app.fusion.completion import (
    CompletionConfig,
    PlaneConfig,
    StreetConfig,
    background_planes,
    complete_surround,
    fill_centre_holes,
    ground_plane,
    is_street,
    street_strip,
)
from app.fusion.completion.street import _row_nanmedian, horizon_fraction
from app.geometry import TeleWideRig


def _corridor(hw=(120, 320)):
    """A street seen along its axis, with exact disparity: a far backdrop (d = 1), a level road with its
    horizon at row 60 (d = 0.4 (y - 60)) and two walls along the street (d = 0.08 and 0.07 times the
    distance from the vanishing column); the nearest surface is seen. The centre is the truth inside the
    tele FOV (rows 30-90, columns 80-240) and nothing outside."""
    rig = TeleWideRig.centred(hw, zoom=2.0)
    x0, _, x1, _ = rig.tele_rect
    cx = (x0 + x1 - 1) / 2.0
    ys, xs = np.mgrid[:hw[0], :hw[1]].astype(np.float32)
    road = 0.4 * (ys - 60)
    walls = np.where(xs < cx, 0.08 * (cx - xs), 0.07 * (xs - cx))
    truth = np.maximum.reduce([np.ones_like(ys), road, walls]).astype(np.float32)
    is_road = road >= np.maximum(walls, 1)
    return rig, truth, is_road, np.where(rig.tele_mask(), truth, np.nan).astype(np.float32)


def test_street_sides_continue_walls_along_the_street_and_the_road_along_its_rows():
    rig, truth, is_road, centre = _corridor()
    x0, y0, x1, y1 = rig.tele_rect
    # each row on its own (smooth_rows=0): the rows where the edge switches between road and wall are then
    # exact too (test_street_sides_vote_over_neighbouring_rows has the default)
    exact = StreetConfig(smooth_rows=0.0)
    on = background_planes(centre, rig, config=PlaneConfig(street=exact))
    off = background_planes(centre, rig, config=PlaneConfig(street=StreetConfig(enabled=False)))
    sides = np.zeros(truth.shape, bool)
    sides[y0:y1, :x0] = sides[y0:y1, x1:] = True
    # rows whose FOV edge shows a wall (nearer than the road by more than road_tol_px): the wall continues;
    # rows whose edge is the road: the road's value
    road_plane = 0.4 * (np.arange(truth.shape[0], dtype=np.float32)[:, None] - 60)
    edge_is_wall, edge_is_road = np.zeros(truth.shape, bool), np.zeros(truth.shape, bool)
    for cols, edge in ((slice(None, x0), x0 + 3), (slice(x1, None), x1 - 4)):
        edge_is_wall[:, cols] = truth[:, edge:edge + 1] > road_plane + StreetConfig().road_tol_px
        edge_is_road[:, cols] = is_road[:, edge:edge + 1]
    wall, road = sides & edge_is_wall, sides & edge_is_road & is_road
    assert wall.sum() > 5000 and road.sum() > 500
    assert np.abs(on[wall] - truth[wall]).max() < 0.6
    assert np.abs(on[road] - truth[road]).max() < 1e-3
    assert np.abs(off[wall] - truth[wall]).mean() > 5 * np.abs(on[wall] - truth[wall]).mean() + 2


def test_street_sides_vote_over_neighbouring_rows():
    """A few rows whose matches at the FOV's edge are wrong (here 8 px too near): alone, each continues its
    wrong value along the whole side; with the default smoothing its neighbours outvote it."""
    rig, truth, _, centre = _corridor()
    x0, _, x1, _ = rig.tele_rect
    bad = slice(40, 44)  # wall rows on both sides
    centre[bad, x0:x0 + 16] += 8.0
    centre[bad, x1 - 16:x1] += 8.0
    alone = background_planes(centre, rig, config=PlaneConfig(street=StreetConfig(smooth_rows=0.0)))
    voted = background_planes(centre, rig, config=PlaneConfig(street=StreetConfig()))
    sides = (bad, np.r_[0:x0, x1:truth.shape[1]])
    assert np.abs(alone[sides] - truth[sides]).min() > 4
    assert np.abs(voted[sides] - truth[sides]).max() < 0.6


def test_upright_surfaces_continue_down_to_the_ground():
    rig, truth, _, _ = _corridor()
    y1 = rig.tele_rect[3]
    # a car in the FOV's last rows (d = 16: it stands on the road where the road reaches 16, row 100)
    car = (slice(80, 120), slice(120, 160))
    truth[car] = np.maximum(truth[car], 16.0)
    truth[y1:100, 120:160] = np.maximum(truth[y1:100, 120:160], 16.0)
    centre = np.where(rig.tele_mask(), truth, np.nan).astype(np.float32)
    down = background_planes(centre, rig, config=PlaneConfig(street=StreetConfig()))
    ground_only = background_planes(centre, rig, config=PlaneConfig(street=StreetConfig(down_to_ground=False)))
    below_car = (slice(y1, 100), slice(124, 156))
    np.testing.assert_allclose(down[below_car], 16.0, atol=1e-3)
    assert np.abs(ground_only[below_car] - 16.0).mean() > 1.5  # the road alone: 12 to 15.6
    road_below = (slice(100, 120), slice(124, 156))  # in front of the car's base: the road again
    np.testing.assert_allclose(down[road_below], truth[road_below], atol=0.05)


def test_ground_plane_horizon_is_the_roads_zero_row_under_any_seed():
    """The corridor's road reaches zero disparity at row 60 of 120: the ground plane of the FOV's bottom
    rows says so whatever RANSAC's seed (exact data has one plane), and that is a street's horizon."""
    rig, _, _, centre = _corridor()
    valid = np.isfinite(centre)
    for seed in (1000, 1001, 7):
        ground = ground_plane(centre, valid, rig, PlaneConfig(), seed=seed)
        assert abs(horizon_fraction(ground, rig) - 0.5) < 0.01
        assert is_street(ground, rig, StreetConfig())
        assert not is_street(ground, rig, StreetConfig(horizon=(0.55, 0.7)))


def test_street_sides_leave_a_room_unchanged():
    """A floor that recedes toward a horizon far above the image (a room, a close-up): not a street."""
    hw = (120, 320)
    rig = TeleWideRig.centred(hw, zoom=2.0)
    ys = np.mgrid[:hw[0], :hw[1]][0].astype(np.float32)
    centre = np.where(rig.tele_mask(), 30.0 + 0.2 * ys, np.nan).astype(np.float32)
    a, b, c = ground_plane(centre, np.isfinite(centre), rig, PlaneConfig())
    assert not is_street((a, b, c), rig, StreetConfig())
    on = complete_surround(np.zeros(hw + (3,), np.uint8), centre, None, rig)
    off = complete_surround(np.zeros(hw + (3,), np.uint8), centre, None, rig,
                            CompletionConfig(planes=PlaneConfig(street=StreetConfig(enabled=False))))
    np.testing.assert_array_equal(on[0], off[0])


def test_street_sides_fill_the_strip_of_the_fov_that_the_tele_does_not_see():
    """The strip along the FOV's left edge has no match (its points lie left of the tele image): it is the
    street side continued, not the row's first match held constant."""
    rig, truth, is_road, centre = _corridor()
    x0, y0, _, y1 = rig.tele_rect
    strip = (slice(y0, y1), slice(x0, x0 + 12))
    centre[strip] = np.nan
    wide = np.zeros(truth.shape + (3,), np.uint8)
    planes = PlaneConfig(street=StreetConfig(smooth_rows=0.0))
    on, _ = complete_surround(wide, centre, None, rig, CompletionConfig(planes=planes))
    off, _ = complete_surround(wide, centre, None, rig, CompletionConfig(
        planes=dataclasses.replace(planes, street=dataclasses.replace(planes.street, hidden_strip=False))))
    # rows that are road all along the strip and its first matches, or wall clearly in front of the road
    # (within road_tol_px of it, a wall's row continues as road: as beside the FOV, see above)
    road_plane = 0.4 * (np.arange(y0, y1, dtype=np.float32) - 60)
    near_edge = slice(x0, x0 + 12 + StreetConfig().edge_matches)
    in_front = truth[y0:y1, x0 + 12] > road_plane + StreetConfig().road_tol_px
    wall = ~is_road[y0:y1, near_edge].any(axis=1) & in_front
    clear = is_road[y0:y1, near_edge].all(axis=1) | wall
    assert clear.sum() > 0.8 * (y1 - y0)
    err_on = np.abs(on[strip] - truth[strip])[clear]
    err_off = np.abs(off[strip] - truth[strip])[clear]
    assert err_on.max() < 0.1
    assert err_off.max() > 0.8 and err_off.mean() > 5 * err_on.mean() + 0.2
    # the decision modes close the FOV's holes with the same strip
    closed, _ = fill_centre_holes(centre, np.isfinite(centre).astype(np.float32), rig, background=True,
                                  strip=street_strip(centre, None, rig, planes))
    np.testing.assert_allclose(closed[strip], on[strip])
    # a room has no street strip
    room = np.where(rig.tele_mask(), 30.0 + 0.2 * np.mgrid[:120, :320][0], np.nan).astype(np.float32)
    assert street_strip(room, None, rig) is None


def test_row_median_is_numpys_nanmedian():
    rng = np.random.default_rng(3)
    for k in (1, 2, 5, 8):
        table = rng.normal(10, 5, (500, k)).astype(np.float32)
        table[rng.random(table.shape) < 0.4] = np.nan
        table = table[np.isfinite(table).any(axis=1)]  # the callers pass rows that hold a value
        got = _row_nanmedian(table)
        assert got.dtype == np.float32 and np.array_equal(got, np.nanmedian(table, axis=1))
