"""Synthetic inputs of the right shapes and ranges for each network, for the benchmark and the smoke
tests. They exercise the code paths (every enabled channel, sparse samples, NaN-free values); they are
not meant to look like real data."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from app.nets.mt_tw_smnet import MTTWSMNet
from app.nets.shg_fusion import SHGFusion
from app.nets.side_net import SIDENet


def example_inputs(net: nn.Module, batch: int, hw: tuple[int, int], seed: int = 0) -> dict[str, Tensor]:
    """Keyword arguments for ``net(**inputs)``: images (B, 3, H, W) in [0, 1], disparities (B, H, W)
    in [0, maxdisp) px, sparse maps with about 20 % samples. ``hw`` must suit ``net.cfg.input_multiple``."""
    g = torch.Generator().manual_seed(seed)
    h, w = hw

    def image() -> Tensor:
        return torch.rand(batch, 3, h, w, generator=g)

    def disparity(maxdisp: int) -> Tensor:
        return torch.rand(batch, h, w, generator=g) * (maxdisp - 1)

    if isinstance(net, MTTWSMNet):
        return {"left": image(), "right": image()}
    if isinstance(net, SIDENet):
        cfg = net.cfg
        inputs = {"image": image()}
        if cfg.sparse_channel:
            keep = torch.rand(batch, h, w, generator=g) < 0.2
            inputs["sparse"] = disparity(cfg.maxdisp) * keep
            if cfg.validity_channel:
                inputs["valid"] = keep.float()
        if cfg.prior_channel:
            inputs["prior"] = disparity(cfg.maxdisp)
        return inputs
    if isinstance(net, SHGFusion):
        inputs = {"disp_a": disparity(net.cfg.maxdisp), "disp_b": disparity(net.cfg.maxdisp)}
        if net.cfg.image_channel:
            inputs["image"] = image()
        return inputs
    raise TypeError(f"no example inputs for {type(net).__name__}")
