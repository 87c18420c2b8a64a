import math

import cv2
import numpy as np
import pytest

from app.errors import InvalidInput
from app.render import DEFAULT_MAX_RADIUS, MAX_RADIUS_LIMIT, render_bokeh
from app.render.bokeh import layer_radii
from app.render.lens import disc_kernel
from app.render.tone import linear_to_srgb8, srgb8_to_linear


def step_scene(make_texture, near=30.0, far=10.0):
    """A 96 x 160 texture; its left half is at ``near`` px of disparity, the right half at ``far``."""
    img = make_texture(96, 160)
    d = np.full((96, 160), far, np.float32)
    d[:, :80] = near
    return img, d


def square_scene(fg_value, bg, fg_disp, bg_disp, size=(80, 120), box=(20, 60, 40, 80)):
    """A uniform square (rows box[0]:box[1], cols box[2]:box[3]) over a background image ``bg``."""
    img = bg.copy()
    y0, y1, x0, x1 = box
    img[y0:y1, x0:x1] = fg_value
    d = np.full(size, bg_disp, np.float32)
    d[y0:y1, x0:x1] = fg_disp
    return img, d


def test_the_focused_plane_is_returned_unchanged_and_the_rest_is_blurred(make_texture, sharpness):
    img, d = step_scene(make_texture)
    out = render_bokeh(img, d, (20, 48), strength=0.5)
    # Radius 0 and full coverage by the nearest layer: the in-focus half is bit-exact, up to its edge.
    np.testing.assert_array_equal(out[:, :80], img[:, :80])
    assert sharpness(out, slice(8, 88), slice(100, 152)) < 0.1 * sharpness(img, slice(8, 88), slice(100, 152))


def test_blur_grows_with_the_disparity_distance_from_the_focus(make_texture, sharpness):
    img = make_texture(64, 256)
    d = np.empty((64, 256), np.float32)
    plane_disparities = (40.0, 36.0, 32.0, 24.0)          # radius 0, 2, 4, 8 px at strength 0.5
    for i, disp in enumerate(plane_disparities):
        d[:, 64 * i:64 * (i + 1)] = disp
    out = render_bokeh(img, d, (32, 32), strength=0.5)
    ratios = [sharpness(out, slice(12, 52), slice(64 * i + 14, 64 * i + 50)) /
              sharpness(img, slice(12, 52), slice(64 * i + 14, 64 * i + 50)) for i in range(4)]
    assert ratios[0] == pytest.approx(1.0)
    assert all(b < 0.6 * a for a, b in zip(ratios, ratios[1:])), ratios


def test_sharp_foreground_does_not_bleed_onto_the_blurred_background(make_texture):
    dark_bg = make_texture(80, 120, lo=10, hi=50)
    img, d = square_scene(235, dark_bg, fg_disp=40.0, bg_disp=10.0)
    out = render_bokeh(img, d, (60, 40), strength=1.0)          # background radius 16 px
    ring = np.zeros((80, 120), bool)
    ring[17:63, 37:83] = True                                   # 3 px around the square...
    ring[20:60, 40:80] = False                                  # ...but not the square itself
    assert out[ring].max() <= 60                                # the dark texture's range, plus blur
    np.testing.assert_array_equal(out[20:60, 40:80], 235)      # the square itself stays sharp
    # One global blur would have spread the square over the ring: the check above can tell.
    kernel = disc_kernel(16.0)
    naive = linear_to_srgb8(cv2.filter2D(srgb8_to_linear(img), -1, kernel, borderType=cv2.BORDER_REFLECT))
    assert naive[ring].mean() > 120


def test_blurred_foreground_leaves_no_dark_halo():
    bg = np.full((80, 120, 3), 200, np.uint8)
    img, d = square_scene(110, bg, fg_disp=30.0, bg_disp=10.0)
    out = render_bokeh(img, d, (5, 5), strength=0.5)            # background in focus, square r = 10 px
    row = out[40, :, 0].astype(int)
    assert row.min() >= 110 - 1 and row.max() <= 200 + 1       # nothing darker than either side
    assert row[:28].min() >= 199 and row[52:68].max() <= 111   # far from the edge: pure bg, pure fg
    # The square's blur spreads onto the background as a translucent fringe, falling monotonically.
    assert 110 < row[37] < 200 and np.all(np.diff(row[30:40]) <= 0)


def test_highlight_boost_makes_brighter_bokeh_and_leaves_focused_pixels_alone():
    img = np.full((64, 96, 3), 12, np.uint8)
    img[30:33, 60:63] = 255                                      # a small light, out of focus
    img[10:20, 10:20] = 255                                      # a bright patch, in focus
    d = np.full((64, 96), 10.0, np.float32)
    d[:, :40] = 40.0
    plain = render_bokeh(img, d, (15, 15), strength=0.5, max_radius=8)
    boosted = render_bokeh(img, d, (15, 15), strength=0.5, max_radius=8, highlight_boost=8.0)
    np.testing.assert_array_equal(boosted[:, :30], plain[:, :30])
    np.testing.assert_array_equal(boosted[:, :30], img[:, :30])
    assert boosted[31, 61, 0] > plain[31, 61, 0] + 40
    # The light became a disc of about the requested radius, not a dot.
    lit = boosted[:, 45:, 0] > 40
    assert 2 * 6 <= lit.any(axis=0).sum() <= 2 * 10


def test_postprocess_blurs_a_disconnected_false_foreground(make_texture, sharpness):
    img = make_texture(64, 140)
    d = np.full((64, 140), 5.0, np.float32)
    d[10:40, 10:40] = 40.0
    d[10:50, 80:120] = 40.0                 # at the focus depth but not connected to the focus object
    blob = (slice(14, 46), slice(84, 116))
    with_pp = render_bokeh(img, d, (25, 25), strength=0.5)
    without = render_bokeh(img, d, (25, 25), strength=0.5, postprocess=False)
    np.testing.assert_array_equal(without[blob], img[blob])
    assert sharpness(with_pp, *blob) < 0.1 * sharpness(img, *blob)
    np.testing.assert_array_equal(with_pp[10:40, 10:40], img[10:40, 10:40])


def test_invalid_disparities_are_filled_from_the_nearest_valid_pixel(make_texture):
    img, d = step_scene(make_texture)
    holed = d.copy()
    holed[30:50, 100:140] = np.nan          # a hole in the background
    holed[40, 30] = np.inf                  # and one in the focused plane, under the focus point
    np.testing.assert_array_equal(render_bokeh(img, holed, (30, 40)), render_bokeh(img, d, (30, 40)))


def test_render_is_deterministic_and_leaves_its_inputs_alone(make_texture):
    img, d = step_scene(make_texture)
    d[0, 0] = np.nan
    img0, d0 = img.copy(), d.copy()
    a = render_bokeh(img, d, (100.4, 20.7), highlight_boost=1.0)
    b = render_bokeh(img, d, (100.4, 20.7), highlight_boost=1.0)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(img, img0)
    np.testing.assert_array_equal(d, d0)
    assert a.dtype == np.uint8 and a.shape == img.shape


@pytest.mark.parametrize("kwargs", [{"strength": 0.0}, {"max_radius": 0.0}])
def test_no_blur_returns_the_image(make_texture, kwargs):
    img, d = step_scene(make_texture)
    np.testing.assert_array_equal(render_bokeh(img, d, (20, 20), **kwargs), img)


def test_layers_are_bounded_symmetric_and_reach_the_maximum():
    r = layer_radii(DEFAULT_MAX_RADIUS)
    np.testing.assert_array_equal(r, -r[::-1])
    assert r[0] == -DEFAULT_MAX_RADIUS and r[len(r) // 2] == 0 and np.all(np.diff(r) > 0)
    assert len(r) <= 21 and len(layer_radii(MAX_RADIUS_LIMIT)) <= 31
    np.testing.assert_array_equal(layer_radii(0.0), [0.0])


@pytest.mark.parametrize("kwargs, message", [
    ({"strength": math.nan}, "strength"), ({"strength": -0.1}, "strength"),
    ({"strength": math.inf}, "strength"), ({"max_radius": -1.0}, "max_radius"),
    ({"max_radius": math.nan}, "max_radius"), ({"max_radius": MAX_RADIUS_LIMIT + 1}, "max_radius"),
    ({"highlight_boost": -1.0}, "highlight_boost"), ({"highlight_boost": 1e30}, "highlight_boost"),
    ({"strength": True}, "strength"), ({"focus_xy": (160, 10)}, r"x must be in \[0, 159\]"),
    ({"focus_xy": (5, -2)}, "off the image"),
])
def test_bad_parameters_are_refused(make_texture, kwargs, message):
    img, d = step_scene(make_texture)
    args = {"focus_xy": (10, 10), **kwargs}
    with pytest.raises(InvalidInput, match=message):
        render_bokeh(img, d, **args)


def test_bad_images_and_maps_are_refused(make_texture):
    img, d = step_scene(make_texture)
    with pytest.raises(InvalidInput, match="no valid pixel"):
        render_bokeh(img, np.full_like(d, np.nan), (10, 10))
    with pytest.raises(InvalidInput, match="uint8"):
        render_bokeh(img.astype(np.float32), d, (10, 10))
    with pytest.raises(InvalidInput, match="160x96"):
        render_bokeh(img[:50], d, (10, 10))


# -- two scales: an image larger than the grid its disparity was computed on -------------------------------
def test_a_two_scale_render_keeps_the_focused_plane_and_blurs_the_rest_like_the_full_render(make_texture,
                                                                                             sharpness):
    img = make_texture(240, 400)
    d = np.full((240, 400), 10.0, np.float32)
    d[:, :200] = 40.0
    full = render_bokeh(img, d, (60, 120), strength=0.5)
    two = render_bokeh(img, d, (60, 120), strength=0.5, work_hw=(60, 100))
    assert two.shape == img.shape
    # in focus: every input pixel's detail is kept (2 x 2 blocks, finer than the 4x smaller grid)
    assert np.abs(two[:, :190].astype(int) - img[:, :190]).max() <= 1
    # out of focus: as blurred as the full-size render, and close to it
    rows, cols = slice(20, 220), slice(240, 380)
    assert sharpness(two, rows, cols) < 0.1 * sharpness(img, rows, cols)
    assert np.abs(two[rows, cols].astype(int) - full[rows, cols]).mean() < 3


def test_a_render_grid_of_the_images_size_is_the_full_size_render(make_texture):
    img, d = step_scene(make_texture)
    assert np.array_equal(render_bokeh(img, d, (20, 48), work_hw=d.shape), render_bokeh(img, d, (20, 48)))
    with pytest.raises(InvalidInput, match="render grid"):
        render_bokeh(img, d, (20, 48), work_hw=(4, 4))
