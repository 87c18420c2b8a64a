"""PSMNet's feature extractor: a strided conv stem, four residual layers, spatial pyramid pooling.

(B, in_channels, H, W) -> (B, out_channels, H/4, W/4). H and W must be multiples of 4.

Paper profile (Sec. III-A): three 3x3 convs (the first with stride 2, 3 -> 32), residual layers of
3 blocks @32, 16 @64 (stride 2, reaching 1/4 resolution), 3 @128 (dilation 2), 3 @128 (dilation 4);
SPP with average pools 64, 32, 16, 8, each followed by a 1x1 conv to 32 channels and bilinear
up-sampling; the pooled maps are concatenated with the 64- and 128-channel layers, then a 3x3 conv to
128 and a 1x1 conv to 32. The dilations are the PSMNet paper's (its released code uses 1 and 2).

SPP pool-size rule: a pool of size k over an (h, w) map uses the kernel (and stride)
``(min(k, h), min(k, w))``. On maps smaller than the pool it becomes a global average along that axis
instead of failing, so small crops (tests, tiny images) go through the same code as full images;
at the paper's training crop (256x512 -> a 64x128 map) no pool is clamped.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from app.nets.blocks import BasicBlock, ConvBnReLU
from app.nets.config import SerializableConfig


@dataclass(frozen=True)
class FeatureConfig(SerializableConfig):
    """Architecture of the feature extractor. Lengths of the ``layer_*`` tuples must agree.

    stem_channels / stem_convs: the 3x3 stem (first conv has stride 2).
    layer_*:        one residual layer each: number of BasicBlocks, width, stride of its first block,
                    dilation of all its blocks. The stem's 2 times the product of the strides must be 4.
    skip_layer:     index of the layer whose output is concatenated with the last layer and the SPP
                    branches (PSMNet: layer 1, the 64-channel one).
    spp_pools:      average-pool sizes at 1/4 resolution (clamped to the map, see the module doc);
                    empty disables SPP.
    spp_channels:   width of each SPP branch.
    fuse_channels / out_channels: the final 3x3 conv and 1x1 projection.
    """

    stem_channels: int = 32
    stem_convs: int = 3
    layer_blocks: tuple[int, ...] = (3, 16, 3, 3)
    layer_channels: tuple[int, ...] = (32, 64, 128, 128)
    layer_strides: tuple[int, ...] = (1, 2, 1, 1)
    layer_dilations: tuple[int, ...] = (1, 1, 2, 4)
    skip_layer: int = 1
    spp_pools: tuple[int, ...] = (64, 32, 16, 8)
    spp_channels: int = 32
    fuse_channels: int = 128
    out_channels: int = 32

    def __post_init__(self) -> None:
        n = len(self.layer_blocks)
        if not (len(self.layer_channels) == len(self.layer_strides) == len(self.layer_dilations) == n):
            raise ValueError("FeatureConfig: layer_blocks/channels/strides/dilations differ in length")
        if n == 0 or min(self.layer_blocks) < 1 or self.stem_convs < 1:
            raise ValueError("FeatureConfig: need >= 1 stem conv and >= 1 block per layer")
        stride = 2
        for s in self.layer_strides:
            stride *= s
        if stride != 4:
            raise ValueError(f"FeatureConfig: total stride must be 4 (1/4 resolution), got {stride}")
        if not 0 <= self.skip_layer < n:
            raise ValueError(f"FeatureConfig: skip_layer {self.skip_layer} not in [0, {n})")
        if any(k < 1 for k in self.spp_pools):
            raise ValueError("FeatureConfig: SPP pool sizes must be >= 1")

    @property
    def concat_channels(self) -> int:
        return (self.layer_channels[self.skip_layer] + self.layer_channels[-1]
                + len(self.spp_pools) * self.spp_channels)


PAPER = FeatureConfig()
LITE = FeatureConfig(stem_channels=16, stem_convs=2, layer_blocks=(1, 2, 1, 1),
                     layer_channels=(16, 32, 48, 48), layer_dilations=(1, 1, 2, 4),
                     spp_pools=(32, 16, 8, 4), spp_channels=8, fuse_channels=48, out_channels=32)
TINY = FeatureConfig(stem_channels=8, stem_convs=1, layer_blocks=(1, 1, 1, 1),
                     layer_channels=(8, 8, 8, 8), spp_pools=(64, 4), spp_channels=4,
                     fuse_channels=8, out_channels=8)
PROFILES: dict[str, FeatureConfig] = {"paper": PAPER, "lite": LITE, "tiny": TINY}


def clamped_pool(size: int, hw: tuple[int, int]) -> tuple[int, int]:
    """The SPP rule: kernel = stride = ``(min(size, h), min(size, w))``."""
    return min(size, hw[0]), min(size, hw[1])


class FeatureExtractor(nn.Module):
    """(B, in_channels, H, W) -> (B, cfg.out_channels, H/4, W/4); H, W multiples of 4.

    ``in_channels`` is not part of the config because the owner decides it (3 for RGB, 4+ for RGBD).
    """

    def __init__(self, cfg: FeatureConfig, in_channels: int = 3) -> None:
        super().__init__()
        self.cfg = cfg
        c = cfg.stem_channels
        self.stem = nn.Sequential(ConvBnReLU(in_channels, c, 3, stride=2),
                                  *(ConvBnReLU(c, c) for _ in range(cfg.stem_convs - 1)))
        layers = []
        cin = c
        for blocks, cout, stride, dilation in zip(cfg.layer_blocks, cfg.layer_channels,
                                                  cfg.layer_strides, cfg.layer_dilations):
            layers.append(nn.Sequential(BasicBlock(cin, cout, stride, dilation),
                                        *(BasicBlock(cout, cout, 1, dilation) for _ in range(blocks - 1))))
            cin = cout
        self.layers = nn.ModuleList(layers)
        self.spp = nn.ModuleList(ConvBnReLU(cin, cfg.spp_channels, 1) for _ in cfg.spp_pools)
        self.fuse = nn.Sequential(ConvBnReLU(cfg.concat_channels, cfg.fuse_channels),
                                  nn.Conv2d(cfg.fuse_channels, cfg.out_channels, 1, bias=False))

    @classmethod
    def from_config(cls, cfg: FeatureConfig, in_channels: int = 3) -> FeatureExtractor:
        return cls(cfg, in_channels)

    def forward(self, x: Tensor) -> Tensor:
        if x.dim() != 4 or x.shape[-2] % 4 or x.shape[-1] % 4:
            raise ValueError(f"expected (B, C, H, W) with H, W multiples of 4, got {tuple(x.shape)}")
        out = self.stem(x)
        skip = out
        for i, layer in enumerate(self.layers):
            out = layer(out)
            if i == self.cfg.skip_layer:
                skip = out
        hw = (out.shape[-2], out.shape[-1])
        branches = [skip, out]
        for size, conv in zip(self.cfg.spp_pools, self.spp):
            k = clamped_pool(size, hw)
            pooled = conv(F.avg_pool2d(out, kernel_size=k, stride=k))
            branches.append(F.interpolate(pooled, size=hw, mode="bilinear", align_corners=False))
        return self.fuse(torch.cat(branches, dim=1))
