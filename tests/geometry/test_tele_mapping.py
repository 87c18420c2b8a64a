"""The tele-to-wide map at infinity: its conventions agree with the T/W conventions' resizes, and
rectifying a tele rendered through a map gives back the tele of the rectified rig."""

import cv2
import numpy as np
import pytest

from app.geometry import TeleWideRig, tele_to_wide_frame
from app.geometry.homography import apply_map, map_corners_px, map_rect_px
from app.geometry.tele_mapping import perturbed_map, rectified_rig, rectify_tele, render_tele, rig_tele_to_wide


def _texture(hw, seed=0):
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 255, (hw[0] // 3 + 1, hw[1] // 3 + 1, 3), dtype=np.uint8)
    return cv2.resize(small, (hw[1], hw[0]), interpolation=cv2.INTER_CUBIC)


def test_a_rig_map_is_the_resize_the_w_convention_does():
    rig = TeleWideRig.from_rect((120, 300), (60, 30, 240, 90), tele_hw=(120, 360))
    rng = np.random.default_rng(2)
    smooth = cv2.resize(rng.integers(0, 255, (12, 36, 3), dtype=np.uint8), (360, 120), interpolation=cv2.INTER_CUBIC)
    placed = tele_to_wide_frame(smooth, rig).astype(float)  # cv2.resize of the tele onto the rectangle

    def through(H):  # wide pixel (x, y) shows tele pixel H^-1(x, y)
        ys, xs = np.mgrid[35:85, 70:230].astype(np.float64)
        u, v = apply_map(np.linalg.inv(H), xs, ys)
        return cv2.remap(smooth, u.astype(np.float32), v.astype(np.float32), cv2.INTER_LINEAR).astype(float)

    H = rig_tele_to_wide(rig)
    half_px_off = H.copy()
    half_px_off[:2, 2] += 0.5
    err = np.abs(placed[35:85, 70:230] - through(H)).mean()
    assert err < 0.5 and err < np.abs(placed[35:85, 70:230] - through(half_px_off)).mean() / 3
    assert map_rect_px(H, rig.tele_hw) == pytest.approx((60, 30, 240, 90))
    assert np.allclose(map_corners_px(H, rig.tele_hw), [[60, 30], [240, 30], [240, 90], [60, 90]])


def test_a_perfect_rig_is_rectified_to_itself_without_resampling():
    rig = TeleWideRig.centred((375, 1242), 2.0, tele_hw=(188, 621))
    tele = _texture(rig.tele_hw)
    same = rectified_rig(rig_tele_to_wide(rig), rig.wide_hw, rig.tele_hw)
    assert same == rig
    assert rectify_tele(tele, rig_tele_to_wide(rig), same) is tele


@pytest.mark.parametrize("scale, rot, dy", [(1.04, 0.8, -6.0), (0.95, -1.0, 4.5), (1.0, 0.0, 2.5)])
def test_rectifying_a_rendered_tele_gives_the_rectified_rigs_tele(scale, rot, dy):
    right = _texture((300, 800), seed=1)
    nominal = TeleWideRig.centred((300, 800), 2.0, tele_hw=(300, 800))  # a 2x tele: 2 tele px per wide px
    H = perturbed_map(nominal, scale, rot, dy)
    tele = render_tele(right, H, nominal.tele_hw)
    rig = rectified_rig(H, nominal.wide_hw, nominal.tele_hw)
    fx0, fy0, fx1, fy1 = map_rect_px(H, nominal.tele_hw)
    assert all(abs(a - b) <= 0.5 for a, b in zip(rig.tele_rect, (fx0, fy0, fx1, fy1)))
    assert rig.tele_px_per_wide_px == pytest.approx(2.0 / scale, rel=0.01)
    rectified = rectify_tele(tele, H, rig)
    x0, y0, x1, y1 = rig.tele_rect
    ideal = cv2.resize(right[y0:y1, x0:x1], (rig.tele_hw[1], rig.tele_hw[0]), interpolation=cv2.INTER_CUBIC)
    inner = (slice(30, -30), slice(30, -30))  # the corners of a rolled tele have no source pixels
    err = np.abs(rectified[inner].astype(float) - ideal[inner].astype(float)).mean()
    unrectified = np.abs(cv2.resize(tele, (rig.tele_hw[1], rig.tele_hw[0]))[inner].astype(float)
                         - ideal[inner].astype(float)).mean()
    assert err < 4 and err < unrectified / 3, (err, unrectified)
