"""The W and T conventions on a rendered fronto-parallel plane: both recover the same disparity."""

import numpy as np
import pytest
import torch

from app.geometry import (InputPadder, TeleWideRig, depth_m_to_disparity, disparity_to_depth_m,
                          tele_disparity_to_wide, tele_to_wide_frame, wide_crop_to_tele)


def _best_shift(a: np.ndarray, b: np.ndarray, shifts, valid=None) -> int:
    """The integer shift s minimising |a[:, x + s] - b[:, x]| over columns where both exist."""
    errs = []
    for s in shifts:
        w = a.shape[1]
        lo, hi = max(0, -s), min(w, w - s)
        da = a[:, lo + s:hi + s].astype(float)
        db = b[:, lo:hi].astype(float)
        m = np.ones(db.shape[:2], bool) if valid is None else valid[:, lo:hi]
        errs.append(np.abs(da - db)[m].mean())
    return shifts[int(np.argmin(errs))]


def test_w_and_t_conventions_agree_on_a_planar_scene(pair):
    rig = TeleWideRig.centred(pair.wide.shape[:2], tele_hw=pair.tele.shape[:2])
    # W: the tele resampled into the wide frame matches the wide image shifted by d wide pixels
    right_w = tele_to_wide_frame(pair.tele, rig)
    inside = rig.tele_mask()
    assert (right_w[~inside] == 0).all()
    rows, cols = rig.slices
    d_w = _best_shift(pair.wide[rows], right_w[rows], list(range(0, 8)), inside[rows])
    # T: the wide crop up-sampled to tele pixels matches the tele shifted by zoom * d tele pixels
    left_t = wide_crop_to_tele(pair.wide, rig)
    assert left_t.shape == pair.tele.shape
    d_t_tele = _best_shift(left_t, pair.tele, list(range(0, 16)))
    assert d_w == pair.disparity_px
    assert d_t_tele / rig.tele_px_per_wide_px == pytest.approx(pair.disparity_px)


def test_tele_disparity_to_wide_divides_by_the_zoom_and_keeps_holes():
    rig = TeleWideRig.centred((100, 200))
    d_tele = np.full(rig.tele_hw, 10.0, np.float32)
    d_tele[:20, :40] = np.nan
    wide = tele_disparity_to_wide(d_tele, rig)
    inside = rig.tele_mask()
    assert np.isnan(wide[~inside]).all()
    vals = wide[inside]
    assert np.nanmax(np.abs(vals - 5.0)) < 1e-5
    x0, y0, _, _ = rig.tele_rect
    assert np.isnan(wide[y0 + 2, x0 + 2]) and np.isfinite(wide[y0 + 30, x0 + 60])


@pytest.mark.parametrize("hw", [(37, 53), (64, 128), (1, 17), (33, 32)])
def test_pad_unpad_is_exact_on_odd_sizes(hw):
    x = torch.arange(hw[0] * hw[1], dtype=torch.float32).reshape(1, 1, *hw)
    padder = InputPadder(hw, 16)
    (p,) = padder.pad(x)
    assert p.shape[-2] % 16 == 0 and p.shape[-1] % 16 == 0
    assert torch.equal(padder.unpad(p), x)


def test_unpad_without_padding_returns_everything():
    # PSMNet's x[..., :-0] would be empty; ours is exact
    x = torch.rand(1, 3, 32, 64)
    padder = InputPadder((32, 64), 16)
    assert padder.padded_hw == (32, 64)
    assert torch.equal(padder.unpad(padder.pad(x)[0]), x)


def test_disparity_depth_round_trip_and_invalid():
    d = np.array([[10.0, 0.0, np.nan, 50.0]], np.float32)
    z = disparity_to_depth_m(d, focal_px=720.0, baseline_m=0.54)
    assert z[0, 0] == pytest.approx(720 * 0.54 / 10)
    assert np.isnan(z[0, 1]) and np.isnan(z[0, 2])
    back = depth_m_to_disparity(z, 720.0, 0.54)
    assert back[0, 3] == pytest.approx(50.0)
    with pytest.raises(ValueError, match="focal_px"):
        disparity_to_depth_m(d, float("nan"), 0.5)
