"""The 2D convolutions' weights in channels-last order, for serving on the CPU.

oneDNN, which runs PyTorch's CPU convolutions, works in a channels-last (NHWC) layout: with weights in the
default NCHW order every convolution reorders its input and output. With the weights channels-last the
convolution picks that layout for its output too, so a chain of convolutions stays in it. On a 1242x375
``full`` request (2 cores, the validation split's colour frame) RGBD-SHG-SIDENet went from 55 to 40 ms and
SHG-Fusion from 29 to 27 (median of 7, the two layouts alternating in one process); the answers differ by
float rounding only (at most 2e-4 px; ``tests/nets/test_memory_layout.py``).

Only the 4D weights of ``Conv2d`` and ``ConvTranspose2d`` change: a 3D convolution (MT-TW-SMNet's cost
volume) has no channels-last order of rank 4, and everything else is layout-agnostic.
"""

from __future__ import annotations

import torch
from torch import nn


def to_channels_last(net: nn.Module) -> nn.Module:
    """Put every 2D convolution's weight of ``net`` in channels-last order (in place); returns ``net``."""
    for module in net.modules():
        if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
            module.weight.data = module.weight.data.contiguous(memory_format=torch.channels_last)
    return net
