"""Channels-last convolution weights for serving (app/nets/memory_layout.py): every 2D convolution's weight
channels-last, 3D ones untouched, and the service's torch networks come that way."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch
from torch import nn

from app.nets import NETWORKS, build_network
from app.nets.memory_layout import to_channels_last

STORE = Path(__file__).resolve().parents[2] / "model_store"


def _layouts(net: nn.Module) -> tuple[int, int, int]:
    """(2D convs channels-last, 2D convs not, 3D convs channels-last-3d)."""
    convs2d = [m.weight for m in net.modules() if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d))]
    convs3d = [m.weight for m in net.modules() if isinstance(m, (nn.Conv3d, nn.ConvTranspose3d))]
    # a 1x1 kernel or a single input channel is both layouts at once: it counts as channels-last
    last = sum(w.is_contiguous(memory_format=torch.channels_last) for w in convs2d)
    return last, len(convs2d) - last, sum(w.is_contiguous(memory_format=torch.channels_last_3d)
                                          and not w.is_contiguous() for w in convs3d)


@pytest.mark.parametrize("name", sorted(NETWORKS))
def test_every_2d_convolution_goes_channels_last_and_3d_ones_stay(name):
    # that the answers stay the same is tests/nets/test_folding.py's, for every serving transform
    net = build_network(name, "tiny").eval()
    assert _layouts(net)[1] > 0  # built in the default order
    last, other, last3d = _layouts(to_channels_last(copy.deepcopy(net)))
    assert last > 0 and other == 0 and last3d == 0


def test_the_service_loads_its_torch_networks_channels_last():
    from app.inference.registry import ModelRegistry

    registry = ModelRegistry.load(STORE)
    for card in registry.cards():
        if card.loaded:
            last, other, _ = _layouts(registry.get(card.name).net)
            assert last > 0 and other == 0, card.name
