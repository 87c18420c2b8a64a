"""D1/EPE on hand-computed cases, including the 3 px AND 5 % rule and NaN predictions."""

import math

import numpy as np
import pytest

from app.errors import InvalidInput
from app.evaluation import MetricAccumulator, evaluate_map, pixel_errors
from app.geometry import TeleWideRig

# an 8x8 wide frame whose tele FOV is the centred 4x4 block
RIG = TeleWideRig.from_rect((8, 8), (2, 2, 6, 6), (4, 4))


def test_d1_needs_both_3px_and_5_percent():
    gt = np.array([10.0, 10.0, 100.0, 100.0, 60.0])
    pred = np.array([13.5, 12.9, 104.0, 94.9, 63.01])
    err, wrong = pixel_errors(pred, gt)
    np.testing.assert_allclose(err, [3.5, 2.9, 4.0, 5.1, 3.01], atol=1e-6)
    # 3.5 > 3 and > 0.5; 2.9 < 3; 4 > 3 but < 5; 5.1 > 3 and > 5; 3.01 > 3 and > 3.0
    assert wrong.tolist() == [True, False, False, True, True]


def test_nan_prediction_is_wrong_with_gt_sized_error():
    err, wrong = pixel_errors(np.array([np.nan, np.inf]), np.array([7.0, 20.0]))
    assert wrong.tolist() == [True, True]
    np.testing.assert_allclose(err, [7.0, 20.0])


def test_regions_and_labelled_pixels():
    gt = np.full((8, 8), 20.0, np.float32)
    gt[0, :] = np.inf   # unlabelled (Middlebury style)
    gt[1, 0] = 0.0      # unlabelled (KITTI style)
    pred = gt.copy()
    pred[3, 3] = 30.0   # centre: error 10, wrong
    pred[3, 4] = 21.0   # centre: error 1, right
    pred[7, 7] = np.nan  # surround: wrong, error 20
    r = evaluate_map(pred, gt, RIG)
    n_cen, n_sur = 16, 64 - 16 - 8 - 1
    assert (r["n_cen"], r["n_sur"], r["n_all"]) == (n_cen, n_sur, n_cen + n_sur)
    assert r["d1_cen"] == pytest.approx(100 * 1 / n_cen)
    assert r["d1_sur"] == pytest.approx(100 * 1 / n_sur)
    assert r["d1_all"] == pytest.approx(100 * 2 / (n_cen + n_sur))
    assert r["epe_cen"] == pytest.approx(11 / n_cen)
    assert r["epe_sur"] == pytest.approx(20 / n_sur)
    assert r["density_sur"] == pytest.approx(1 - 1 / n_sur)


def test_valid_mask_and_empty_region():
    gt = np.full((8, 8), 10.0, np.float32)
    pred = gt + 5  # every pixel wrong (5 > 3 and > 0.5)
    r = evaluate_map(pred, gt, RIG, valid=RIG.tele_mask())
    assert r["d1_cen"] == 100.0 and r["epe_cen"] == pytest.approx(5.0)
    assert r["n_sur"] == 0 and math.isnan(r["d1_sur"]) and math.isnan(r["epe_sur"])


def test_accumulator_is_pixel_weighted():
    gt_a = np.full((8, 8), 10.0, np.float32)
    gt_b = np.full((8, 8), np.inf, np.float32)
    gt_b[2:6, 2:4] = 10.0  # 8 labelled centre pixels
    pred_a = gt_a.copy()   # 64 right pixels
    pred_b = np.where(np.isfinite(gt_b), 20.0, np.nan)  # 8 wrong pixels
    acc = MetricAccumulator()
    acc.add(pred_a, gt_a, RIG)
    acc.add(pred_b, gt_b, RIG)
    r = acc.result()
    assert r["samples"] == 2 and r["n_all"] == 72
    assert r["d1_all"] == pytest.approx(100 * 8 / 72)   # not the mean of 0 % and 100 %
    assert r["d1_cen"] == pytest.approx(100 * 8 / 24)
    assert r["epe_all"] == pytest.approx(80 / 72)


def test_shape_mismatch_is_refused():
    with pytest.raises(InvalidInput):
        evaluate_map(np.zeros((8, 7)), np.zeros((8, 8)), RIG)
