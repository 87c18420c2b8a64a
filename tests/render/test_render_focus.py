import numpy as np
import pytest

from app.errors import InvalidInput
from app.geometry.resample import fill_invalid_nearest
from app.render import postprocess_for_focus
from app.render.focus import BAND_HIGH, BAND_LOW, check_focus_xy, suppress_disparity

BACKGROUND, NEAR = 5.0, 40.0


def two_blob_scene() -> np.ndarray:
    """Background at 5 px; the focused object (rows 10-40, cols 10-40) and a disconnected false
    foreground (rows 10-50, cols 80-120) both at 40 px."""
    d = np.full((64, 140), BACKGROUND, np.float32)
    d[10:40, 10:40] = NEAR
    d[10:50, 80:120] = NEAR
    return d


def test_false_foreground_blob_leaves_the_band_and_the_focus_component_is_kept():
    d = two_blob_scene()
    out = postprocess_for_focus(d, (25, 25))
    np.testing.assert_array_equal(out[10:40, 10:40], NEAR)           # the focus component
    outside = np.ones(d.shape, bool)
    outside[10:50, 80:120] = False
    np.testing.assert_array_equal(out[outside], d[outside])          # everything but the blob
    blob = out[10:50, 80:120]
    assert blob.max() < BAND_LOW * NEAR and blob.min() > 0           # out of the band, not behind infinity
    # Deeper inside the blob means more suppressed: edge > one in > centre.
    assert blob[0, 20] > blob[1, 20] > blob[20, 20]
    assert d[10, 80] == NEAR                                          # the input was not modified


def test_the_focus_picks_which_blob_is_kept():
    out = postprocess_for_focus(two_blob_scene(), (100, 30))
    np.testing.assert_array_equal(out[10:50, 80:120], NEAR)
    assert out[10:40, 10:40].max() < BAND_LOW * NEAR


def test_band_is_relative_to_the_focus_disparity_and_connectivity_keeps_touching_regions():
    d = np.full((40, 60), BACKGROUND, np.float32)
    d[5:35, 5:25] = NEAR
    d[5:35, 25:45] = NEAR * BAND_HIGH * 0.99      # touching the focus object, inside the band
    d[5:35, 50:55] = NEAR * BAND_HIGH * 1.05      # disconnected but outside the band: untouched
    np.testing.assert_array_equal(postprocess_for_focus(d, (10, 20)), d)


def test_focus_on_an_invalid_pixel_uses_the_nearest_valid_one_and_nan_stays_nan():
    d = two_blob_scene()
    d[20:30, 20:30] = np.nan
    d[0, :] = np.inf
    out = postprocess_for_focus(d, (24, 24))
    assert np.isnan(out[20:30, 20:30]).all() and np.isnan(out[0]).all()
    np.testing.assert_array_equal(out[10:20, 10:40], NEAR)            # the focus blob is still kept
    assert out[10:50, 80:120].max() < BAND_LOW * NEAR


def test_suppression_is_monotone_and_bounded():
    p = np.linspace(1, 50, 200, dtype=np.float32)
    s = suppress_disparity(np.full_like(p, 10.0), p)
    assert (np.diff(s) < 0).all() and (s > 0).all() and s[0] == pytest.approx(10 / 3)


def test_fill_invalid_takes_the_nearest_valid_value():
    d = np.full((8, 20), np.nan, np.float32)
    d[:, :6] = 10.0
    d[:, 14:] = 30.0
    out = fill_invalid_nearest(d)
    np.testing.assert_array_equal(out[:, :10], 10.0)
    np.testing.assert_array_equal(out[:, 10:], 30.0)


@pytest.mark.parametrize("focus", [(140, 10), (-1, 10), (10, 64), (139.5, 3), (np.nan, 3), (1,), "ab"])
def test_off_image_or_malformed_focus_is_refused(focus):
    with pytest.raises(InvalidInput):
        postprocess_for_focus(two_blob_scene(), focus)


def test_off_image_message_gives_the_valid_range():
    with pytest.raises(InvalidInput, match=r"x must be in \[0, 139\] and y in \[0, 63\]"):
        check_focus_xy((200, 5), (64, 140))
    assert check_focus_xy((12.6, 3.2), (64, 140)) == (13, 3)


def test_all_invalid_map_is_refused():
    with pytest.raises(InvalidInput, match="no valid pixel"):
        postprocess_for_focus(np.full((4, 4), np.nan, np.float32), (1, 1))
