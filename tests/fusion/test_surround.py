"""Surround completion: dense output, the centre kept, and better than a constant fill on a ground plane."""

import dataclasses

import numpy as np
import pytest

from app.dataclass_io import config_to_dict
from app.errors import InvalidInput
from app.evaluation import evaluate_map
from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.surround import (
    METHODS,
    CompletionConfig,
    PlaneConfig,
    StreetConfig,
    background_planes,
    complete_surround,
    completion_from_record,
    fill_centre_holes,
    fit_plane_robust,
    geodesic_fill,
    ground_plane,
    is_street,
    row_fill,
    street_strip,
)
from app.geometry import TeleWideRig


@pytest.fixture(scope="module")
def ground_centre(ground_scene):
    """SGBM's centre estimate on the slanted-ground scene, with its confidence."""
    s = ground_scene
    return classical_stereo(s.wide, s.tele, s.rig, SgbmConfig(max_disparity_wide_px=24.0))


def test_row_fill_hand_case():
    rig = TeleWideRig.from_rect((9, 10), (3, 3, 7, 7), (4, 4))
    centre = np.full((9, 10), np.nan, np.float32)
    centre[3, 3:7] = [1, 2, 3, 4]
    centre[4, 3:7] = [5, np.nan, np.nan, 8]
    centre[5, 3:7] = [9, 10, 11, 12]
    centre[6, 3:7] = np.nan  # a row of the FOV without any estimate
    filled, conf = row_fill(centre, rig)
    np.testing.assert_array_equal(filled[3], [1, 1, 1, 1, 2, 3, 4, 4, 4, 4])
    np.testing.assert_array_equal(filled[4, 3:7], [5, 5, 8, 8])  # holes: nearest in row (ties go left)
    np.testing.assert_array_equal(filled[0], filled[3])  # rows above copy the top row with values
    np.testing.assert_array_equal(filled[6], filled[5])  # rows without values copy the nearest row
    np.testing.assert_array_equal(filled[8], filled[5])
    assert conf[3, 4] == 1.0 and 0 < conf[0, 0] < conf[3, 0] < 1.0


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


def test_robust_plane_ignores_outliers_and_the_object_in_front():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 100, 400), rng.uniform(0, 50, 400)
    d = 2.0 + 0.05 * x + 0.1 * y
    d[:150] += 15.0     # 37 % of the points on a nearer object
    d[150:170] = 0.0    # 5 % gross mismatches behind
    p = fit_plane_robust(x, y, d, inlier_px=1.0, iters=64, behind_penalty=1.0)
    np.testing.assert_allclose(p, [0.05, 0.1, 2.0], atol=1e-6)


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


def test_no_centre_values_gives_no_estimate():
    rig = TeleWideRig.centred((32, 48), 2.0)
    wide = np.zeros((32, 48, 3), np.uint8)
    dense, conf = complete_surround(wide, np.full((32, 48), np.nan, np.float32), None, rig)
    assert np.isnan(dense).all() and np.all(conf == 0)


def test_config_refuses_nonsense():
    with pytest.raises(InvalidInput):
        CompletionConfig(method="magic")
    with pytest.raises(InvalidInput):
        PlaneConfig(quantile=0.0)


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


def test_line_fit_without_horizontal_slope():
    rng = np.random.default_rng(0)
    y = rng.uniform(0, 100, 300)
    x = rng.uniform(0, 500, 300)
    d = 0.3 * y + 2.0
    d[:60] += 25.0  # 20 % outliers: a car on the road
    a, b, c = fit_plane_robust(x, y, d, inlier_px=1.0, iters=64, slope_x=False)
    assert (a, round(b, 4), round(c, 3)) == (0.0, 0.3, 2.0)


# -- street sides --------------------------------------------------------------------------------------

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


def test_completion_records_without_street_sides_read_as_made_without_them():
    old = config_to_dict(CompletionConfig())
    del old["planes"]["street"]
    assert completion_from_record(old).planes.street.enabled is False
    first_street = config_to_dict(CompletionConfig())
    for added in ("hidden_strip", "smooth_rows"):
        del first_street["planes"]["street"][added]
    street = completion_from_record(first_street).planes.street
    assert street.enabled is True and street.hidden_strip is False and street.smooth_rows == 0.0
    assert completion_from_record(config_to_dict(CompletionConfig())) == CompletionConfig()
    with pytest.raises(InvalidInput):
        StreetConfig(horizon=(0.8, 0.2))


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
