"""FGS seam smoothing changes pixels only in the strip around the tele border and softens the step."""

import numpy as np

from app.fusion.seam import SeamConfig, smooth_seam
from app.geometry import TeleWideRig


def _step_scene(rng):
    rig = TeleWideRig.centred((64, 96), 2.0)
    wide = rng.integers(90, 110, size=(64, 96, 3), dtype=np.uint8)  # flat-ish colour: FGS can smooth
    merged = np.where(rig.tele_mask(), 20.0, 8.0).astype(np.float32)  # the DS step at the border
    return rig, wide, merged


def test_only_the_strip_changes_and_the_step_softens():
    rig, wide, merged = _step_scene(np.random.default_rng(0))
    cfg = SeamConfig(width_px=6)
    out = smooth_seam(wide, merged, rig, cfg)
    strip = rig.seam_mask(cfg.width_px)
    np.testing.assert_array_equal(out[~strip], merged[~strip])
    assert np.abs(out[strip] - merged[strip]).max() > 1.0
    x0, y0, _, y1 = rig.tele_rect
    row = (y0 + y1) // 2
    step_before = merged[row, x0] - merged[row, x0 - 1]
    step_after = out[row, x0] - out[row, x0 - 1]
    assert step_after < 0.5 * step_before
    assert np.all((out >= 8.0 - 1e-3) & (out <= 20.0 + 1e-3))  # smoothing does not overshoot


def test_nan_stays_invalid():
    rig, wide, merged = _step_scene(np.random.default_rng(1))
    x0, y0, _, _ = rig.tele_rect
    merged[y0 + 2, x0 - 2] = np.nan
    merged[y0 + 3, x0 + 1] = np.nan
    out = smooth_seam(wide, merged, rig)
    np.testing.assert_array_equal(np.isnan(out), np.isnan(merged))
    # the hole did not pull its neighbours towards 0
    assert out[y0 + 2, x0 - 3] > 7.0 and out[y0 + 3, x0 + 2] > 7.0
