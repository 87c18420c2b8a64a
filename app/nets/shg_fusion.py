"""SHG-Fusion (paper Sec. V-C): deep fusion of two disparity maps with the stacked-hourglass head of
TW-SMNet / SHG-SIDENet.

Inputs: ``disp_a``, ``disp_b`` (B, H, W) or (B, 1, H, W) in input pixels (in the paper: a stereo
estimate and an (RGBD-)SIDE estimate), optionally the wide image (B, 3, H, W) RGB in [0, 1] when
``image_channel``. Disparities are divided by ``maxdisp`` inside; non-finite values count as
"no estimate" (0).

Architecture: a strided conv stem to 1/4 resolution (where the hourglasses of the other networks
work) -> 2D stacked hourglass with ``num_bins`` classifier outputs -> bilinear up-sampling ->
soft-argmax over [0, maxdisp) (the paper), or, with ``residual``, over signed bins in
[-residual_range, +residual_range] added to ``disp_a``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor, nn

from app.nets.blocks import ConvBnReLU, SoftArgmax, StackConfig, StackedHourglass, check_multiples
from app.nets.config import SerializableConfig
from app.nets.normalize import (IMAGENET_MEAN, IMAGENET_STD, ImageNormalize, as_map, check_image,
                                disparity_channel, finite_or_zero)
from app.nets.outputs import NetOutput


@dataclass(frozen=True)
class SHGFusionConfig(SerializableConfig):
    """Architecture, inputs and preprocessing of SHG-Fusion.

    maxdisp:        disparity scale in input pixels.
    image_channel:  also feed the wide image (edges tell where the two maps should be joined).
    stem_channels:  width of the stem (two stride-2 levels of two 3x3 convs each).
    stack / num_bins: the 2D stacked hourglass and its classifier outputs.
    residual / residual_range: predict a signed correction over ``disp_a`` instead of the disparity.
    mean / std:     RGB normalisation (used only with ``image_channel``).
    input_multiple: H and W must be multiples of it (the caller pads); a multiple of 16.
    """

    maxdisp: int = 192
    image_channel: bool = False
    stem_channels: int = 32
    stack: StackConfig = StackConfig(channels=32, num_stacks=3)
    num_bins: int = 192
    residual: bool = False
    residual_range: float = 16.0
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    input_multiple: int = 16

    def __post_init__(self) -> None:
        check_multiples("SHGFusionConfig", self.maxdisp, self.input_multiple)
        if self.num_bins < 2 or self.stem_channels < 1:
            raise ValueError("SHGFusionConfig: num_bins must be >= 2 and stem_channels >= 1")
        if self.residual_range <= 0:
            raise ValueError("SHGFusionConfig: residual_range must be > 0")

    @property
    def in_channels(self) -> int:
        return 2 + 3 * int(self.image_channel)


PROFILES: dict[str, SHGFusionConfig] = {
    "paper": SHGFusionConfig(),
    "lite": SHGFusionConfig(maxdisp=96, image_channel=True, stem_channels=16,
                            stack=StackConfig(channels=24, num_stacks=2, pre_residual=False),
                            num_bins=48),
    "tiny": SHGFusionConfig(maxdisp=16, image_channel=True, stem_channels=4,
                            stack=StackConfig(channels=4, num_stacks=2), num_bins=9,
                            residual=True, residual_range=4.0),
}


class SHGFusion(nn.Module):
    """forward(disp_a, disp_b, image=None) -> NetOutput; see the module docstring."""

    Config: ClassVar[type[SHGFusionConfig]] = SHGFusionConfig
    PROFILES: ClassVar[dict[str, SHGFusionConfig]] = PROFILES

    def __init__(self, cfg: SHGFusionConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.normalize = ImageNormalize(cfg.mean, cfg.std)
        c = cfg.stem_channels
        self.stem = nn.Sequential(ConvBnReLU(cfg.in_channels, c, stride=2), ConvBnReLU(c, c),
                                  ConvBnReLU(c, c, stride=2), ConvBnReLU(c, c))
        self.stack = StackedHourglass(cfg.stack, c, cfg.num_bins, dims=2)
        self.head = (SoftArgmax.signed(cfg.num_bins, cfg.residual_range) if cfg.residual
                     else SoftArgmax.uniform(cfg.num_bins, cfg.maxdisp))

    @classmethod
    def from_config(cls, cfg: SHGFusionConfig) -> SHGFusion:
        return cls(cfg)

    def forward(self, disp_a: Tensor, disp_b: Tensor, image: Tensor | None = None) -> NetOutput:
        """disp_a, disp_b: (B, H, W) or (B, 1, H, W) px; image: (B, 3, H, W) RGB in [0, 1], required
        iff image_channel. Returns disparity (B, H, W) in input pixels."""
        if disp_a.dim() == 4 and disp_a.shape[1] == 1:
            disp_a = disp_a[:, 0]
        if disp_a.dim() != 3:
            raise ValueError(f"disp_a must be (B, H, W) or (B, 1, H, W), got {tuple(disp_a.shape)}")
        hw = (disp_a.shape[-2], disp_a.shape[-1])
        m = self.cfg.input_multiple
        if hw[0] % m or hw[1] % m:
            raise ValueError(f"inputs are {hw[0]}x{hw[1]} (HxW); both must be multiples of {m} "
                             "(pad with app.geometry.InputPadder)")
        disp_b = as_map(disp_b, disp_a.unsqueeze(1), "disp_b")
        channels = [disparity_channel(disp_a, self.cfg.maxdisp), disparity_channel(disp_b, self.cfg.maxdisp)]
        if self.cfg.image_channel:
            if image is None:
                raise ValueError("this SHG-Fusion needs the image input")
            check_image(image, m)
            as_map(disp_a, image, "disp_a")
            channels.append(self.normalize(image))
        elif image is not None:
            raise ValueError("this SHG-Fusion has no image channel; pass image=None")
        logits = self.stack(self.stem(torch.cat(channels, dim=1)))
        offset = finite_or_zero(disp_a) if self.cfg.residual else None
        return self.head.regress(logits, hw, offset)


__all__ = ["SHGFusion", "SHGFusionConfig", "PROFILES"]
