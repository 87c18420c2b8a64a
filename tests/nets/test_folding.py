"""Networks prepared for serving: batch norms folded into their convolutions (app/nets/folding.py) and the
convolutions' weights channels-last (app/nets/memory_layout.py) give the same answers, no batch norm is left
after a convolution, and the service's torch networks come folded."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch
from torch import nn

from app.nets import NETWORKS, build_network
from app.nets.examples import example_inputs
from app.nets.outputs import estimates
from app.nets.folding import fold_batch_norms
from app.nets.memory_layout import to_channels_last

STORE = Path(__file__).resolve().parents[2] / "model_store"


def _norms_after_convs(net: nn.Module) -> int:
    count = 0
    for module in net.modules():
        if isinstance(module, nn.Sequential):
            kids = list(module.children())
            count += sum(isinstance(a, nn.modules.conv._ConvNd)
                         and isinstance(b, nn.modules.batchnorm._BatchNorm) for a, b in zip(kids, kids[1:]))
    return count


def _with_trained_statistics(net: nn.Module) -> nn.Module:
    """Running statistics and affine parameters far from their initial 0/1, so a wrong fold shows."""
    gen = torch.Generator().manual_seed(0)
    for m in net.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            n = m.num_features
            m.running_mean.copy_(torch.randn(n, generator=gen) * 0.5)
            m.running_var.copy_(torch.rand(n, generator=gen) * 2 + 0.1)
            m.weight.data.copy_(torch.rand(n, generator=gen) + 0.5)
            m.bias.data.copy_(torch.randn(n, generator=gen) * 0.2)
    return net.eval()


def _served(net: nn.Module) -> nn.Module:
    """What the service's torch backend does to a loaded network (app/inference/registry.py)."""
    return to_channels_last(fold_batch_norms(net))


@pytest.mark.parametrize("transform", [fold_batch_norms, to_channels_last, _served])
@pytest.mark.parametrize("name", sorted(NETWORKS))
def test_a_network_prepared_for_serving_gives_the_same_answer(name, transform):
    torch.manual_seed(0)
    net = _with_trained_statistics(build_network(name, "tiny"))
    inputs = example_inputs(net, batch=1, hw=(64, 128), seed=3)
    served = transform(copy.deepcopy(net))
    if transform is not to_channels_last:
        assert _norms_after_convs(net) > 0 and _norms_after_convs(served) == 0
    with torch.inference_mode():
        ref, out = net(**inputs), served(**inputs)
    for a, b in zip(estimates(ref), estimates(out), strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            assert torch.allclose(a.disparity, b.disparity, rtol=1e-4, atol=1e-3)
            assert torch.allclose(a.confidence, b.confidence, atol=1e-3)


def test_folding_refuses_a_network_in_training_mode():
    with pytest.raises(ValueError, match="eval mode"):
        fold_batch_norms(build_network("shg-fusion", "tiny").train())


def test_the_service_loads_its_torch_networks_folded():
    from app.inference.registry import ModelRegistry

    registry = ModelRegistry.load(STORE)
    for card in registry.cards():
        if card.loaded:
            net = registry.get(card.name).net
            assert isinstance(net, nn.Module) and _norms_after_convs(net) == 0, card.name
