"""Segment planes: a region of the wide image that the FOV measures continues outside it as its own plane."""

import numpy as np
import pytest

from app.errors import InvalidInput
from app.fusion.completion import CompletionConfig, SegmentConfig, complete_surround, segment_planes
from app.geometry import TeleWideRig


def _scene(hw=(160, 320)):
    """Left half red, a slanted plane d = 10 + 0.02 x; right half blue, a fronto-parallel plane d = 25; a grey
    band at the top that the FOV never reaches. Returns (wide, gt, centre, rig)."""
    H, W = hw
    rig = TeleWideRig.centred(hw)
    wide = np.zeros((H, W, 3), np.uint8)
    wide[:, : W // 2] = (200, 40, 40)
    wide[:, W // 2:] = (40, 40, 200)
    wide[:20] = (128, 128, 128)
    xs = np.arange(W, dtype=np.float32)[None, :].repeat(H, 0)
    gt = np.where(xs < W // 2, 10 + 0.02 * xs, 25.0).astype(np.float32)
    centre = np.where(rig.tele_mask(), gt, np.nan).astype(np.float32)
    return wide, gt, centre, rig


def test_each_measured_region_continues_as_its_plane_and_an_unmeasured_one_is_left_alone():
    wide, gt, centre, rig = _scene()
    out = segment_planes(wide, centre, np.isfinite(centre).astype(np.float32), rig,
                         SegmentConfig(enabled=True, k=100, clip=2.0))
    outside = ~rig.tele_mask()
    filled = np.isfinite(out)
    assert not filled[rig.tele_mask()].any()  # the FOV keeps its measurements
    assert not filled[:20].any()  # the grey band has no measured pixel
    red_blue = outside.copy()
    red_blue[:24] = False  # the smoothed rows where grey meets the colours are regions of their own
    assert filled[red_blue].all()
    np.testing.assert_allclose(out[red_blue], gt[red_blue], atol=0.05)


def test_a_plane_is_held_within_the_regions_measured_range():
    wide, gt, centre, rig = _scene()
    steep = np.where(np.isfinite(centre), 10 + 0.5 * np.arange(gt.shape[1])[None, :], np.nan).astype(np.float32)
    out = segment_planes(wide, steep, np.isfinite(steep).astype(np.float32), rig,
                         SegmentConfig(enabled=True, k=100, clip=1.2))
    red = np.zeros(gt.shape, bool)
    red[20:, : gt.shape[1] // 2] = True
    measured_red = steep[red & rig.tele_mask()]
    assert np.nanmax(out[red]) <= measured_red.max() * 1.2 + 1e-4
    assert np.nanmin(out[red]) >= measured_red.min() / 1.2 - 1e-4


def test_the_completion_uses_segment_planes_outside_a_street_and_a_record_without_them_does_not():
    """A near red object that the FOV's left edge cuts, on a far blue background: the band planes take the
    background's plane (most of the FOV), so without segment planes the object's part far left of the FOV
    is background; with them it keeps its own disparity."""
    from app.dataclass_io import config_to_dict
    from app.fusion.completion import completion_from_record

    H, W = 160, 320
    rig = TeleWideRig.centred((H, W))
    wide = np.zeros((H, W, 3), np.uint8)
    wide[:] = (40, 40, 200)
    wide[:, :110] = (200, 40, 40)
    gt = np.where(np.arange(W)[None, :].repeat(H, 0) < 110, 30.0, 10.0).astype(np.float32)
    centre = np.where(rig.tele_mask(), gt, np.nan).astype(np.float32)
    conf = np.isfinite(centre).astype(np.float32)
    on, _ = complete_surround(wide, centre, conf, rig, CompletionConfig())
    record = config_to_dict(CompletionConfig())
    del record["segments"]
    assert not completion_from_record(record).segments.enabled
    off, _ = complete_surround(wide, centre, conf, rig, completion_from_record(record))
    far_left = np.zeros(gt.shape, bool)
    far_left[:, :30] = True
    assert np.abs(on[far_left] - 30.0).mean() < 0.5
    assert np.abs(off[far_left] - 30.0).mean() > 5.0


@pytest.mark.parametrize("bad", [dict(k=0), dict(min_fraction=1.5), dict(fit="spline"), dict(clip=0.5),
                                 dict(min_pixels=1)])
def test_nonsense_settings_are_refused(bad):
    with pytest.raises(InvalidInput):
        SegmentConfig(**bad)
