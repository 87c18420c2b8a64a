"""Every registered network x profile: forward and backward on a small input, typed outputs, no NaN,
one intermediate per hourglass in training (the final one alone in eval), confidence in [0, 1],
determinism."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from app.nets import NETWORKS, MTOutput, NetOutput, build_network, network_config
from app.nets.examples import example_inputs
from app.nets.mt_tw_smnet import MTTWSMNet
from app.training.losses import output_loss

HW = (64, 128)
CASES = [(name, profile) for name in NETWORKS for profile in ("tiny", "lite", "paper")]


def small_config(name: str, profile: str):
    """The profile, with the paper's 192-px range shrunk to 16 px: a 64x128 test image needs no more,
    and the architecture (blocks, channels, stacks) stays the paper's."""
    cfg = network_config(name, profile)
    if profile == "paper":
        bins = {f: 16 for f in ("sm_bins", "side_bins", "num_bins") if hasattr(cfg, f)}
        cfg = dataclasses.replace(cfg, maxdisp=16, **bins)
    return cfg


def expected_stacks(net: torch.nn.Module) -> list[int]:
    cfg = net.cfg
    if isinstance(net, MTTWSMNet):
        return [cfg.sm_stack.num_stacks] + ([cfg.side_stack.num_stacks] if cfg.side_branch else [])
    return [cfg.stack.num_stacks]


def outputs(result) -> list[NetOutput]:
    if isinstance(result, MTOutput):
        return [o for o in (result.sm, result.side) if o is not None]
    assert isinstance(result, NetOutput)
    return [result]


def check_output(out: NetOutput, batch: int, n_stacks: int) -> None:
    assert out.disparity.shape == (batch, *HW)
    assert len(out.intermediates) == n_stacks
    assert out.intermediates[-1] is out.disparity
    for est in out.intermediates:
        assert est.shape == (batch, *HW) and torch.isfinite(est).all()
    assert out.confidence.shape == (batch, *HW)
    conf = out.confidence.detach()
    assert float(conf.min()) >= 0.0 and float(conf.max()) <= 1.0


@pytest.fixture(params=CASES, ids=[f"{n}-{p}" for n, p in CASES])
def case(request):
    name, profile = request.param
    torch.manual_seed(0)
    return build_network(name, small_config(name, profile).to_dict())


def test_forward_backward(case):
    net = case.train()
    inputs = example_inputs(net, batch=2, hw=HW)
    outs = outputs(net(**inputs))
    assert len(outs) == len(expected_stacks(net))
    gt = torch.rand(2, *HW) * (net.cfg.maxdisp - 1) + 0.5
    loss = torch.zeros(())
    for out, n in zip(outs, expected_stacks(net)):
        check_output(out, 2, n)
        loss = loss + output_loss(out, gt, maxdisp=net.cfg.maxdisp)
    assert torch.isfinite(loss) and loss > 0
    loss.backward()
    missing = [n for n, p in net.named_parameters() if p.grad is None]
    assert not missing, f"parameters without gradient: {missing[:5]}"
    assert all(torch.isfinite(p.grad).all() for p in net.parameters())


def test_eval_is_deterministic(case):
    net = case.eval()
    inputs = example_inputs(net, batch=1, hw=HW, seed=1)
    with torch.inference_mode():
        first, second = outputs(net(**inputs)), outputs(net(**inputs))
    for a, b in zip(first, second):
        check_output(a, 1, 1)  # eval mode regresses the last stack's logits alone (SoftArgmax.regress)
        assert torch.equal(a.disparity, b.disparity) and torch.equal(a.confidence, b.confidence)
        # Direct heads regress over [0, maxdisp); residual heads move the prior (in [0, maxdisp) in the
        # examples) by at most residual_range.
        margin = net.cfg.residual_range if getattr(net.cfg, "residual", False) else 0.0
        assert -margin <= float(a.disparity.min()) and float(a.disparity.max()) < net.cfg.maxdisp + margin


def test_mt_branch_switches():
    net = build_network("mt-tw-smnet", "tiny").eval()
    inputs = example_inputs(net, batch=1, hw=HW)
    with torch.inference_mode():
        side_only = net(inputs["left"], None, run_sm=False, run_side=True)
        sm_only = net(**inputs, run_side=False)
        both = net(**inputs)
    assert side_only.sm is None and side_only.side is not None
    assert sm_only.side is None and sm_only.sm is not None
    # Branches are independent given the shared features: switching one off changes nothing in the other.
    assert torch.allclose(both.side.disparity, side_only.side.disparity)
    assert torch.allclose(both.sm.disparity, sm_only.sm.disparity)

    tiny = network_config("mt-tw-smnet", "tiny").to_dict()
    tw = build_network("mt-tw-smnet", dict(tiny, side_branch=False))
    assert tw.side_stack is None
    assert tw.eval()(**inputs).side is None


def test_inputs_are_checked():
    mt = build_network("mt-tw-smnet", "tiny").eval()
    with pytest.raises(ValueError, match="multiples of 16"):
        mt(torch.rand(1, 3, 60, 128), torch.rand(1, 3, 60, 128))
    with pytest.raises(ValueError, match="right must match"):
        mt(torch.rand(1, 3, 64, 128), None)
    side = build_network("rgbd-shg-sidenet", "tiny").eval()
    with pytest.raises(ValueError, match="needs the prior"):
        side(torch.rand(1, 3, 64, 128), sparse=torch.zeros(1, 64, 128))
    plain = build_network("rgbd-shg-sidenet", dict(network_config("rgbd-shg-sidenet", "tiny").to_dict(),
                                                   sparse_channel=False, validity_channel=False,
                                                   prior_channel=False, residual=False)).eval()
    with pytest.raises(ValueError, match="no sparse channel"):
        plain(torch.rand(1, 3, 64, 128), sparse=torch.zeros(1, 64, 128))


def test_sidenet_accepts_channel_axis_and_nan():
    """(B, 1, H, W) maps give the same result as (B, H, W); NaN disparities count as 'no estimate' (0)."""
    net = build_network("rgbd-shg-sidenet", "tiny").eval()
    x = example_inputs(net, batch=1, hw=HW)
    with torch.inference_mode():
        flat = net(**x).disparity
        chan = net(x["image"], x["sparse"][:, None], x["valid"][:, None], x["prior"][:, None]).disparity
        nan_prior = x["prior"].clone()
        nan_prior[:, :8] = float("nan")
        zero_prior = torch.nan_to_num(nan_prior, nan=0.0)
        a = net(x["image"], x["sparse"], x["valid"], nan_prior).disparity
        b = net(x["image"], x["sparse"], x["valid"], zero_prior).disparity
    assert torch.equal(flat, chan)
    assert torch.isfinite(a).all() and torch.equal(a, b)


@pytest.mark.parametrize("name", list(NETWORKS))
def test_forward_follows_the_device_of_module_and_inputs(name):
    """No tensor is created on a fixed device inside forward: on the 'meta' device (shapes only, no
    data) any CPU tensor made inside forward would fail to mix with the inputs."""
    net = build_network(name, "tiny")
    inputs = {k: v.to("meta") for k, v in example_inputs(net, batch=2, hw=HW).items()}
    net = net.to("meta").train()
    for out in outputs(net(**inputs)):
        assert all(t.device.type == "meta" for t in (out.disparity, out.confidence, *out.intermediates))
        assert out.disparity.shape == (2, *HW)
