import numpy as np
import pytest

from app.geometry import RigError, TeleWideRig


def test_centred_default_is_zoom_2_with_matching_sensors():
    rig = TeleWideRig.centred((375, 1242))
    assert rig.tele_rect == (310, 93, 931, 281)
    assert rig.tele_hw == (375, 1242)
    assert rig.zoom == pytest.approx(2.0)
    assert rig.tele_px_per_wide_px == pytest.approx(2.0)


@pytest.mark.parametrize("zoom", [1.5, 2.0, 3.0, 2.7])
def test_any_zoom_above_one_centres_the_rectangle(zoom):
    H, W = 300, 900
    rig = TeleWideRig.centred((H, W), zoom)
    x0, y0, x1, y1 = rig.tele_rect
    assert x1 - x0 == round(W / zoom) and y1 - y0 == round(H / zoom)
    assert abs((x0 + x1) / 2 - W / 2) <= 1 and abs((y0 + y1) / 2 - H / 2) <= 1
    assert rig.zoom == pytest.approx(zoom, rel=0.01)


@pytest.mark.parametrize("zoom", [1.0, 0.5, float("nan"), float("inf")])
def test_zoom_must_be_above_one(zoom):
    with pytest.raises(RigError, match="zoom"):
        TeleWideRig.centred((100, 200), zoom)


def test_off_centre_rect_and_other_tele_pixel_count():
    rig = TeleWideRig.from_rect((400, 800), (100, 50, 500, 250), tele_hw=(100, 200))
    assert rig.rect_hw == (200, 400)
    assert rig.tele_px_per_wide_px == pytest.approx(0.5)
    assert rig.tele_mask()[50:250, 100:500].all() and rig.tele_mask().sum() == 200 * 400


def test_aspect_mismatch_over_one_percent_is_refused():
    with pytest.raises(RigError, match="aspect"):
        TeleWideRig.from_rect((400, 800), (200, 100, 600, 300), tele_hw=(400, 780))
    TeleWideRig.from_rect((400, 800), (200, 100, 600, 300), tele_hw=(400, 796))  # 0.5 %: accepted


@pytest.mark.parametrize("rect", [(-1, 0, 10, 10), (0, 0, 801, 10), (10, 10, 5, 20), (0, 0, 2, 2)])
def test_rect_out_of_bounds_or_degenerate_is_refused(rect):
    with pytest.raises(RigError):
        TeleWideRig.from_rect((400, 800), rect)


def test_masks_partition_and_seam_straddles_the_border():
    rig = TeleWideRig.centred((120, 200))
    tele, sur = rig.tele_mask(), rig.surround_mask()
    assert not (tele & sur).any() and (tele | sur).all()
    seam = rig.seam_mask(4)
    x0, y0, x1, y1 = rig.tele_rect
    assert seam[y0 + 10, x0 - 4] and seam[y0 + 10, x0 + 3]
    assert not seam[y0 + 10, x0 - 5] and not seam[y0 + 10, x0 + 4]
    assert not seam[(y0 + y1) // 2, (x0 + x1) // 2]
    ring = (np.abs(np.arange(200) - x0) <= 4).sum()
    assert ring == 9


def test_rect_for_a_working_size_keeps_the_relative_rectangle():
    rig = TeleWideRig.centred((375, 1242))
    x0, y0, x1, y1 = rig.rect_for_size((116, 384))
    assert abs(x0 - 96) <= 1 and abs(x1 - 288) <= 1 and abs(y0 - 29) <= 1 and abs(y1 - 87) <= 1
    # tiny working sizes still give a usable rectangle inside the frame
    x0, y0, x1, y1 = TeleWideRig.centred((96, 320), 3.0).rect_for_size((8, 16))
    assert 0 <= x0 < x1 <= 16 and 0 <= y0 < y1 <= 8 and x1 - x0 >= 4
