"""SHG-SIDENet and RGBD-SHG-SIDENet (paper Sec. III-B and IV-A): single-image disparity of the wide
image, optionally guided by disparity channels. One class; the config's flags choose the inputs.

Architecture: TW-SMNet without the right image and the cost volume, the 3D aggregation shrunk to 2D.
The feature extractor (its first conv taking 3 + extra channels) -> 2D stacked hourglass whose
classifiers output ``num_bins`` channels -> bilinear up-sampling -> soft-argmax.

Extra input channels (each (B, H, W) or (B, 1, H, W), disparities in input pixels, divided by
``maxdisp`` inside):

* ``sparse_channel``:   sparse disparity samples (the paper's RGBD input); 0 = no sample.
* ``validity_channel``: 1 where a sparse sample exists, else 0. When not passed it is derived as
  ``sparse > 0``; an explicit mask tells the network "no sample" apart from a true 0 px (infinity).
* ``prior_channel``:    a dense prior disparity, e.g. a classical completion of the tele disparity
  into the surround.
* ``residual``:         predict a correction over the prior, ``d = prior + sum_j r_j p_j`` with
  ``num_bins`` signed bins r_j evenly spread over [-residual_range, +residual_range] px; the paper's
  form (``residual=False``) predicts ``d = sum_j v_j p_j`` over bins in [0, maxdisp).

Non-finite disparity inputs count as "no estimate" and are replaced by 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor, nn

from app.nets import features as feat
from app.nets.blocks import SoftArgmax, StackConfig, StackedHourglass, check_multiples
from app.nets.config import SerializableConfig
from app.nets.efficientnet_lite import LITE0_MEAN, LITE0_STD, Lite0RGBDFeatures, load_imagenet
from app.nets.normalize import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    ImageNormalize,
    as_map,
    check_image,
    disparity_channel,
    finite_or_zero,
)
from app.nets.outputs import NetOutput

ENCODERS = ("conv", "lite0")


@dataclass(frozen=True)
class SIDENetConfig(SerializableConfig):
    """Architecture, inputs and preprocessing of (RGBD-)SHG-SIDENet.

    maxdisp:        disparity scale in input pixels (bins over [0, maxdisp), inputs divided by it).
    features / stack: the extractor and the 2D stacked hourglass.
    encoder:        "conv" (the PSMNet-style ``features`` on every input channel, the paper) or "lite0"
                    (an EfficientNet-Lite0 image encoder that can start from ImageNet weights, with the
                    disparity channels encoded beside it; :class:`app.nets.efficientnet_lite.Lite0RGBDFeatures`,
                    of which ``features`` gives only ``out_channels``). "lite0" wants
                    ``mean``/``std`` = ``LITE0_MEAN``/``LITE0_STD``, the normalisation its weights were trained with.
    num_bins:       classifier outputs: disparity bins over [0, maxdisp) (the paper's D = maxdisp), or
                    the signed residual bins when ``residual``.
    sparse_channel / validity_channel / prior_channel / residual / residual_range: see module doc.
    mean / std:     RGB normalisation applied inside ``forward``.
    input_multiple: H and W must be multiples of it (the caller pads); a multiple of 16.
    """

    maxdisp: int = 192
    features: feat.FeatureConfig = feat.PAPER
    stack: StackConfig = StackConfig(channels=32, num_stacks=3)
    encoder: str = "conv"
    num_bins: int = 192
    sparse_channel: bool = False
    validity_channel: bool = False
    prior_channel: bool = False
    residual: bool = False
    residual_range: float = 16.0
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    input_multiple: int = 16

    def __post_init__(self) -> None:
        check_multiples("SIDENetConfig", self.maxdisp, self.input_multiple)
        if self.num_bins < 2:
            raise ValueError("SIDENetConfig: num_bins must be >= 2")
        if self.residual and not self.prior_channel:
            raise ValueError("SIDENetConfig: residual prediction needs prior_channel (the offset)")
        if self.validity_channel and not self.sparse_channel:
            raise ValueError("SIDENetConfig: validity_channel describes the sparse channel; enable it too")
        if self.residual_range <= 0:
            raise ValueError("SIDENetConfig: residual_range must be > 0")
        if self.encoder not in ENCODERS:
            raise ValueError(f"SIDENetConfig: encoder must be one of {ENCODERS}, got {self.encoder!r}")

    @property
    def in_channels(self) -> int:
        return 3 + int(self.sparse_channel) + int(self.validity_channel) + int(self.prior_channel)


_RGBD = dict(sparse_channel=True, validity_channel=True, prior_channel=True)
PROFILES: dict[str, SIDENetConfig] = {
    # The paper's RGBD-SHG-SIDENet (sparse input); SHG-SIDENet is the same with sparse_channel=False.
    "paper": SIDENetConfig(sparse_channel=True),
    # CPU profile with every guidance channel and the residual head over the prior: fewer bins are
    # needed because the prior already carries the absolute disparity.
    "lite": SIDENetConfig(maxdisp=96, features=feat.LITE,
                          stack=StackConfig(channels=32, num_stacks=2, pre_residual=False),
                          num_bins=33, residual=True, residual_range=16.0, **_RGBD),
    # "lite" with the ImageNet-pretrained EfficientNet-Lite0 image encoder (the surround issue's ablation).
    "lite-lite0": SIDENetConfig(maxdisp=96, features=feat.LITE, encoder="lite0", mean=LITE0_MEAN, std=LITE0_STD,
                                stack=StackConfig(channels=32, num_stacks=2, pre_residual=False),
                                num_bins=33, residual=True, residual_range=16.0, **_RGBD),
    "tiny": SIDENetConfig(maxdisp=16, features=feat.TINY, stack=StackConfig(channels=4, num_stacks=2),
                          num_bins=9, residual=True, residual_range=4.0, **_RGBD),
}


class SIDENet(nn.Module):
    """forward(image, sparse=None, valid=None, prior=None) -> NetOutput; see the module docstring."""

    Config: ClassVar[type[SIDENetConfig]] = SIDENetConfig
    PROFILES: ClassVar[dict[str, SIDENetConfig]] = PROFILES

    def __init__(self, cfg: SIDENetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.normalize = ImageNormalize(cfg.mean, cfg.std)
        self.features: nn.Module = (
            Lite0RGBDFeatures(cfg.in_channels - 3, cfg.features.out_channels) if cfg.encoder == "lite0"
            else feat.FeatureExtractor(cfg.features, in_channels=cfg.in_channels))
        self.stack = StackedHourglass(cfg.stack, cfg.features.out_channels, cfg.num_bins, dims=2)
        self.head = (SoftArgmax.signed(cfg.num_bins, cfg.residual_range) if cfg.residual
                     else SoftArgmax.uniform(cfg.num_bins, cfg.maxdisp))

    @classmethod
    def from_config(cls, cfg: SIDENetConfig) -> SIDENet:
        return cls(cfg)

    def init_pretrained(self) -> None:
        """Start the image encoder from ImageNet weights (``encoder="lite0"`` only; training calls this)."""
        if not isinstance(self.features, Lite0RGBDFeatures):
            raise ValueError(f"encoder {self.cfg.encoder!r} has no pretrained weights; use encoder='lite0'")
        load_imagenet(self.features.encoder)

    def forward(self, image: Tensor, sparse: Tensor | None = None, valid: Tensor | None = None,
                prior: Tensor | None = None) -> NetOutput:
        """image: (B, 3, H, W) RGB in [0, 1]; sparse / prior: (B, H, W) px; valid: (B, H, W) {0, 1}
        (bool or float). The maps may also be (B, 1, H, W).

        Each input the config enables is required (``valid`` defaults to ``sparse > 0``); one it does
        not enable must be None. Returns disparity in input pixels.
        """
        hw = check_image(image, self.cfg.input_multiple)
        channels = [self.normalize(image)]
        sparse = self._take("sparse", sparse, self.cfg.sparse_channel, image)
        if sparse is not None:
            channels.append(disparity_channel(sparse, self.cfg.maxdisp))
        if self.cfg.validity_channel and valid is None:
            assert sparse is not None
            valid = torch.isfinite(sparse) & (sparse > 0)
        valid = self._take("valid", valid, self.cfg.validity_channel, image)
        if valid is not None:
            channels.append(valid.to(image.dtype).unsqueeze(1))
        prior = self._take("prior", prior, self.cfg.prior_channel, image)
        if prior is not None:
            channels.append(disparity_channel(prior, self.cfg.maxdisp))
        logits = self.stack(self.features(torch.cat(channels, dim=1)))
        offset = finite_or_zero(prior) if self.cfg.residual and prior is not None else None
        return self.head.regress(logits, hw, offset)

    @staticmethod
    def _take(name: str, x: Tensor | None, enabled: bool, image: Tensor) -> Tensor | None:
        if not enabled:
            if x is not None:
                raise ValueError(f"this SIDENet has no {name} channel; pass {name}=None")
            return None
        if x is None:
            raise ValueError(f"this SIDENet needs the {name} input")
        return as_map(x, image, name)


__all__ = ["PROFILES", "SIDENet", "SIDENetConfig"]
