"""Losses on hand-computed cases: Huber over labelled pixels only, the D1 surrogate at and around its
threshold, the intermediate weights, the multitask sum, and safe behaviour on empty/NaN ground truth."""

from __future__ import annotations

import math

import pytest
import torch

from app.nets.outputs import MTOutput, NetOutput
from app.training.losses import (d1_surrogate, huber, intermediate_weights, labelled_mask, multitask_loss,
                                 output_loss, pixel_loss)

NAN, INF = float("nan"), float("inf")


def maps(*rows: list[float]) -> torch.Tensor:
    return torch.tensor([rows], dtype=torch.float32)  # (1, len(rows), W)


def net_output(*estimates: torch.Tensor) -> NetOutput:
    return NetOutput(disparity=estimates[-1], intermediates=list(estimates),
                     confidence=torch.ones_like(estimates[-1]))


def sigmoid(x: float) -> float:
    return 1 / (1 + math.exp(-x))


def test_labelled_mask():
    gt = maps([0.0, 5.0, NAN, INF, 95.0, 96.0, -1.0])
    assert labelled_mask(gt).tolist() == [[[False, True, False, False, True, True, False]]]
    assert labelled_mask(gt, maxdisp=96).tolist() == [[[False, True, False, False, True, False, False]]]
    valid = torch.tensor([[[1, 0, 1, 1, 1, 1, 1]]], dtype=torch.float32)
    assert labelled_mask(gt, valid[:, None], maxdisp=96).tolist() == [[[False] * 4 + [True, False, False]]]


def test_huber_on_labelled_pixels_only():
    pred = maps([0.0, 0.5, 3.0, 7.0, 1.0])
    gt = maps([0.0, 1.0, 1.0, NAN, 200.0])  # 0 = unlabelled, NaN = unlabelled, 200 >= maxdisp
    mask = labelled_mask(gt, maxdisp=96)
    # Labelled errors -0.5 -> 0.5 * 0.25 = 0.125; 2 -> 2 - 0.5 = 1.5. Mean over the 2 labelled pixels.
    assert huber(pred, gt, mask).item() == pytest.approx((0.125 + 1.5) / 2)


def test_d1_surrogate_threshold():
    tau = 0.5
    gt = maps([10.0, 10.0, 100.0, 100.0])
    pred = maps([13.0, 10.0, 105.0, 103.0])
    # Thresholds: max(3, 0.5) = 3 px at gt 10, max(3, 5) = 5 px at gt 100.
    per_pixel = [sigmoid(0.0), sigmoid(-3 / tau), sigmoid(0.0), sigmoid(-2 / tau)]
    mask = labelled_mask(gt)
    assert d1_surrogate(pred, gt, mask, tau).item() == pytest.approx(sum(per_pixel) / 4, rel=1e-5)
    # A gross error counts as one outlier (~1), whatever its size.
    gross = d1_surrogate(maps([80.0]), maps([10.0]), labelled_mask(maps([10.0])), tau)
    assert gross.item() == pytest.approx(1.0)
    huber_only = pixel_loss(pred, gt, mask, "huber")
    mixed = pixel_loss(pred, gt, mask, "huber_d1", d1_weight=2.0, tau=tau)
    assert mixed.item() == pytest.approx(huber_only.item() + 2.0 * sum(per_pixel) / 4, rel=1e-5)
    with pytest.raises(ValueError, match="unknown loss kind"):
        pixel_loss(pred, gt, mask, "l1")


def test_intermediate_weights_psmnet_and_equal():
    assert intermediate_weights(3) == (0.5, 0.7, 1.0)
    assert intermediate_weights(1) == (1.0,)
    assert intermediate_weights(2) == (1.0, 1.0)
    assert intermediate_weights(2, (0.3, 1.0)) == (0.3, 1.0)
    gt = maps([2.0, 4.0])
    e1, e2, e3 = maps([2.0, 6.0]), maps([3.0, 4.0]), maps([2.0, 4.5])
    h = [0.5 * 1.5, 0.5 * 0.5, 0.5 * 0.125]  # mean Huber of each estimate over 2 pixels
    loss = output_loss(net_output(e1, e2, e3), gt)
    assert loss.item() == pytest.approx(0.5 * h[0] + 0.7 * h[1] + 1.0 * h[2])


def test_multitask_loss_is_sm_plus_alpha_side():
    gt = maps([2.0, 4.0])
    sm, side = net_output(maps([3.0, 4.0])), net_output(maps([2.0, 6.0]))
    l_sm, l_side = output_loss(sm, gt).item(), output_loss(side, gt).item()
    assert multitask_loss(MTOutput(sm, side), gt).item() == pytest.approx(l_sm + l_side)
    assert multitask_loss(MTOutput(sm, side), gt, alpha=0.5).item() == pytest.approx(l_sm + 0.5 * l_side)
    assert multitask_loss(MTOutput(sm, None), gt).item() == pytest.approx(l_sm)
    with pytest.raises(ValueError):
        multitask_loss(MTOutput(None, None), gt)


def test_no_labelled_pixels_and_nan_gt_give_finite_gradients():
    pred = torch.tensor([[[1.0, 2.0, 3.0]]], requires_grad=True)
    empty = output_loss(net_output(pred), maps([0.0, NAN, INF]), kind="huber_d1")
    assert empty.item() == 0.0
    empty.backward()
    assert torch.equal(pred.grad, torch.zeros_like(pred))
    pred.grad = None
    loss = output_loss(net_output(pred), maps([NAN, 2.0, 0.0]), kind="huber_d1")
    loss.backward()
    assert torch.isfinite(pred.grad).all() and pred.grad[0, 0, 0] == 0 and pred.grad[0, 0, 2] == 0
