"""Shared blocks: the soft-argmax head (hand-computed), the residual head's sign and range, the
separable up-sampling, hourglass shapes, SPP on maps smaller than its pools, cost volumes by hand."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from app.nets.blocks import Hourglass, SoftArgmax, StackConfig, StackedHourglass
from app.nets.cost_volume import concat_volume, groupwise_correlation_volume
from app.nets.features import PAPER, FeatureExtractor, clamped_pool


def logits_of(probs: list[float]) -> torch.Tensor:
    """(1, K, 1, 1) logits whose softmax is ``probs``."""
    return torch.tensor(probs).log().view(1, -1, 1, 1)


def test_soft_argmax_hand_computed():
    head = SoftArgmax([0.0, 1.0, 2.0])
    value, prob = head(logits_of([0.2, 0.3, 0.5]))
    assert value.shape == (1, 1, 1)
    assert value.item() == pytest.approx(0 * 0.2 + 1 * 0.3 + 2 * 0.5)  # 1.3
    assert torch.allclose(prob.flatten(), torch.tensor([0.2, 0.3, 0.5]))
    # Bins within one width (1 px) of 1.3: 1 and 2 -> 0.3 + 0.5.
    assert head.confidence(prob, value).item() == pytest.approx(0.8)


def test_confidence_peaked_and_flat():
    head = SoftArgmax.uniform(5, 5)  # bins 0..4
    assert head.bins.tolist() == [0, 1, 2, 3, 4]
    value, prob = head(logits_of([0.25, 0.25, 1e-9, 0.25, 0.25]))  # bimodal: mean 2 sits between modes
    assert value.item() == pytest.approx(2.0)
    assert head.confidence(prob, value).item() == pytest.approx(0.5, abs=1e-6)  # bins 1, 2, 3
    value, prob = head(torch.tensor([0, 0, 0, 30.0, 0]).view(1, 5, 1, 1))
    assert value.item() == pytest.approx(3.0, abs=1e-6)
    assert head.confidence(prob, value).item() == pytest.approx(1.0, abs=1e-6)
    assert SoftArgmax.uniform(4, 8).bins.tolist() == [0, 2, 4, 6]


def test_channels_last_logits_give_the_same_estimate():
    # a network served channels-last hands its head channels-last logits, which take another path
    head = SoftArgmax.uniform(48, 96.0)
    logits = torch.randn(2, 48, 12, 20) * 3
    value, prob = head(logits)
    value_cl, prob_cl = head(logits.contiguous(memory_format=torch.channels_last))
    assert prob_cl.shape == prob.shape
    assert torch.allclose(value_cl, value, atol=1e-4) and torch.allclose(prob_cl, prob, atol=1e-6)
    assert torch.allclose(head.confidence(prob_cl, value_cl), head.confidence(prob, value), atol=1e-5)


def test_residual_head_sign_and_range():
    head = SoftArgmax.signed(5, 2.0)
    assert head.bins.tolist() == [-2, -1, 0, 1, 2]
    prior = torch.full((1, 4, 4), 10.0)
    neg = torch.tensor([40.0, 0, 0, 0, 0]).view(1, 5, 1, 1).expand(1, 5, 4, 4)
    out = head.regress([neg, -neg], (4, 4), offset=prior)
    assert torch.allclose(out.intermediates[0], torch.full((1, 4, 4), 8.0), atol=1e-4)  # 10 - 2
    # -neg spreads the mass evenly over bins -1, 0, 1, 2: the correction is +0.5 px, not negative.
    assert torch.allclose(out.disparity, torch.full((1, 4, 4), 10.5), atol=1e-4)
    # In eval mode only the last estimate is computed: the same answer and confidence, one intermediate.
    head.eval()
    final = head.regress([neg, -neg], (4, 4), offset=prior)
    assert len(final.intermediates) == 1 and final.intermediates[0] is final.disparity
    assert torch.equal(final.disparity, out.disparity) and torch.equal(final.confidence, out.confidence)
    # Whatever the logits, the correction stays within [-range, +range].
    value, _ = head(torch.randn(3, 5, 6, 6) * 10)
    assert float(value.min()) >= -2.0 - 1e-5 and float(value.max()) <= 2.0 + 1e-5


def test_separable_upsampling_equals_trilinear():
    head = SoftArgmax.uniform(32, 32)
    volume = torch.randn(2, 1, 6, 10, 8)  # (B, 1, h, w, d): disparity last
    ours = head.upsample(volume, (24, 40))
    ref = F.interpolate(volume, size=(24, 40, 32), mode="trilinear", align_corners=False)
    assert ours.shape == (2, 32, 24, 40) and ours.is_contiguous()
    assert torch.allclose(ours, ref.squeeze(1).permute(0, 3, 1, 2), atol=1e-5)


@pytest.mark.parametrize("dims,shape", [(2, (1, 4, 8, 12)), (3, (1, 4, 8, 12, 4))])
def test_hourglass_and_stack_shapes(dims, shape):
    x = torch.randn(*shape)
    out, pre, post = Hourglass(4, dims)(x, None, None)
    assert out.shape == x.shape
    assert pre.shape[1] == 8 and pre.shape[2:] == tuple(s // 2 for s in shape[2:]) == post.shape[2:]
    logits = StackedHourglass(StackConfig(4, 3), in_channels=4, out_channels=5, dims=dims)(x)
    assert len(logits) == 3 and all(lg.shape == (1, 5, *shape[2:]) for lg in logits)


def test_spp_on_input_smaller_than_the_pools():
    assert clamped_pool(64, (16, 40)) == (16, 40)
    assert clamped_pool(8, (16, 40)) == (8, 8)
    torch.manual_seed(0)
    net = FeatureExtractor(PAPER).eval()  # pools 64, 32, 16, 8 on a 16x16 map: 64 and 32 are clamped
    with torch.inference_mode():
        out = net(torch.rand(1, 3, 64, 64))
    assert out.shape == (1, PAPER.out_channels, 16, 16) and torch.isfinite(out).all()
    with pytest.raises(ValueError, match="multiples of 4"):
        net(torch.rand(1, 3, 30, 64))


def test_concat_volume_by_hand():
    left = torch.tensor([1.0, 2, 3, 4]).view(1, 1, 1, 4)
    right = torch.tensor([10.0, 20, 30, 40]).view(1, 1, 1, 4)
    vol = concat_volume(left, right, 3)
    assert vol.shape == (1, 2, 1, 4, 3)  # (B, 2C, h, w, D)
    assert vol[0, 0, 0, :, 0].tolist() == [1, 2, 3, 4] and vol[0, 1, 0, :, 0].tolist() == [10, 20, 30, 40]
    # Shift d pairs left pixel x with right pixel x - d; x < d has no partner and is 0.
    assert vol[0, 0, 0, :, 2].tolist() == [0, 0, 3, 4] and vol[0, 1, 0, :, 2].tolist() == [0, 0, 10, 20]
    # More shifts than pixels: the shifts beyond the width have no partner anywhere.
    wide = concat_volume(left, right, 6)
    assert torch.equal(wide[..., :3], vol) and not wide[..., 4:].any()


def test_groupwise_correlation_by_hand():
    left = torch.tensor([[1.0, 2, 3], [1.0, 1, 1]]).view(1, 2, 1, 3)
    right = torch.tensor([[4.0, 5, 6], [2.0, 2, 2]]).view(1, 2, 1, 3)
    vol = groupwise_correlation_volume(left, right, 2, groups=1)
    assert vol.shape == (1, 1, 1, 3, 2)
    assert vol[0, 0, 0, :, 0].tolist() == [(4 + 2) / 2, (10 + 2) / 2, (18 + 2) / 2]
    assert vol[0, 0, 0, :, 1].tolist() == [0, (2 * 4 + 2) / 2, (3 * 5 + 2) / 2]
    with pytest.raises(ValueError, match="groups"):
        groupwise_correlation_volume(left, right, 2, groups=3)
    assert not math.isnan(vol.sum().item())
