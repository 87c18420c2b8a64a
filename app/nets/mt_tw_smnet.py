"""MT-TW-SMNet (paper Sec. III-C): one feature extractor shared by a stereo-matching (SM) branch and a
single-image (SIDE) branch. With ``side_branch=False`` the same class is TW-SMNet(W) (Sec. III-A).

Inputs, both (B, 3, H, W) float RGB in [0, 1], H and W multiples of ``cfg.input_multiple``:

* ``left``: the wide image;
* ``right``: the tele image in the W convention (down-sampled and zero-padded into the wide frame,
  see :func:`app.geometry.tele_to_wide_frame`). The whole right image is normalised, so its zero
  padding becomes the constant ``-mean/std``; that is the same in training and inference.

SM branch: features of both images at 1/4 resolution -> cost volume over ``maxdisp / 4`` shifts ->
3D stacked hourglass (one 1-channel logit volume per hourglass) -> trilinear up-sampling to
(H, W, sm_bins) -> softmax over the bins -> ``d = sum_j v_j p_j`` with v_j = j * maxdisp / sm_bins
(the paper and PSMNet: sm_bins = maxdisp, v_j = j px).

SIDE branch: the left features -> the same stacked-hourglass design in 2D whose classifiers output
``side_bins`` channels -> bilinear up-sampling to (H, W) -> the same soft-argmax.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from torch import Tensor, nn

from app.nets import features as feat
from app.nets.blocks import SoftArgmax, StackConfig, StackedHourglass, check_multiples
from app.nets.config import SerializableConfig
from app.nets.cost_volume import VOLUMES, build_volume, volume_channels
from app.nets.normalize import IMAGENET_MEAN, IMAGENET_STD, ImageNormalize, check_image
from app.nets.outputs import MTOutput


@dataclass(frozen=True)
class MTTWSMNetConfig(SerializableConfig):
    """Architecture and preprocessing of MT-TW-SMNet / TW-SMNet(W).

    maxdisp:        disparity range [0, maxdisp) in input pixels; multiple of 16.
    features:       the shared extractor (1/4 resolution).
    volume:         "concat" (PSMNet, paper) or "gwc" (group-wise correlation, ``volume_groups``
                    groups; must divide ``features.out_channels``).
    sm_stack:       the 3D stacked hourglass of the SM branch.
    sm_bins:        bins of the SM soft-argmax at full resolution, uniform over [0, maxdisp); fewer
                    than maxdisp (coarser than 1 px) cuts the full-resolution softmax, which dominates
                    the head's cost; the expectation is still sub-bin.
    side_branch:    False gives TW-SMNet(W): no SIDE branch, ``MTOutput.side`` is always None.
    side_stack / side_bins: the 2D stacked hourglass of the SIDE branch and its number of disparity
                    bins (uniform over [0, maxdisp); the paper's D = maxdisp).
    mean / std:     RGB normalisation applied inside ``forward``.
    input_multiple: H and W must be multiples of it (the caller pads); a multiple of 16.
    """

    maxdisp: int = 192
    features: feat.FeatureConfig = feat.PAPER
    volume: str = "concat"
    volume_groups: int = 8
    sm_stack: StackConfig = StackConfig(channels=32, num_stacks=3)
    sm_bins: int = 192
    side_branch: bool = True
    side_stack: StackConfig = StackConfig(channels=32, num_stacks=3)
    side_bins: int = 192
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    input_multiple: int = 16

    def __post_init__(self) -> None:
        check_multiples("MTTWSMNetConfig", self.maxdisp, self.input_multiple)
        if self.volume not in VOLUMES:
            raise ValueError(f"MTTWSMNetConfig: volume must be one of {VOLUMES}, got {self.volume!r}")
        if self.volume == "gwc" and self.features.out_channels % self.volume_groups:
            raise ValueError("MTTWSMNetConfig: volume_groups must divide features.out_channels")
        if self.side_bins < 2 or self.sm_bins < 2:
            raise ValueError("MTTWSMNetConfig: sm_bins and side_bins must be >= 2")


PROFILES: dict[str, MTTWSMNetConfig] = {
    "paper": MTTWSMNetConfig(),
    # CPU profile, for the predictor's ~192x640 working resolution: cheap features, a group-wise
    # correlation volume (8 channels instead of the 2 x 32 of concatenation) feeding one narrow 3D
    # hourglass without dres1, 2-px bins at full resolution, and one 2D hourglass for the SIDE branch.
    "lite": MTTWSMNetConfig(maxdisp=96, features=feat.LITE, volume="gwc", volume_groups=8,
                            sm_stack=StackConfig(channels=8, num_stacks=1, pre_residual=False), sm_bins=48,
                            side_stack=StackConfig(channels=24, num_stacks=1, pre_residual=False),
                            side_bins=48),
    "tiny": MTTWSMNetConfig(maxdisp=16, features=feat.TINY,
                            sm_stack=StackConfig(channels=4, num_stacks=2), sm_bins=16,
                            side_stack=StackConfig(channels=4, num_stacks=2), side_bins=8),
}


class MTTWSMNet(nn.Module):
    """forward(left, right, run_sm=True, run_side=True) -> MTOutput; see the module docstring."""

    Config: ClassVar[type[MTTWSMNetConfig]] = MTTWSMNetConfig
    PROFILES: ClassVar[dict[str, MTTWSMNetConfig]] = PROFILES

    def __init__(self, cfg: MTTWSMNetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.normalize = ImageNormalize(cfg.mean, cfg.std)
        self.features = feat.FeatureExtractor(cfg.features, in_channels=3)
        in_3d = volume_channels(cfg.volume, cfg.features.out_channels, cfg.volume_groups)
        self.sm_stack = StackedHourglass(cfg.sm_stack, in_3d, 1, dims=3)
        self.sm_head = SoftArgmax.uniform(cfg.sm_bins, cfg.maxdisp)
        self.side_stack: StackedHourglass | None = None
        self.side_head: SoftArgmax | None = None
        if cfg.side_branch:
            self.side_stack = StackedHourglass(cfg.side_stack, cfg.features.out_channels, cfg.side_bins,
                                               dims=2)
            self.side_head = SoftArgmax.uniform(cfg.side_bins, cfg.maxdisp)

    @classmethod
    def from_config(cls, cfg: MTTWSMNetConfig) -> MTTWSMNet:
        return cls(cfg)

    def forward(self, left: Tensor, right: Tensor | None = None, run_sm: bool = True,
                run_side: bool = True) -> MTOutput:
        """left, right: (B, 3, H, W) RGB in [0, 1]. ``right`` may be None when ``run_sm`` is False.

        Returns MTOutput whose ``sm`` / ``side`` are NetOutputs in input pixels, or None for a branch
        not run (``run_*`` False) or absent (``side_branch`` False).
        """
        hw = check_image(left, self.cfg.input_multiple, "left")
        if run_sm and (right is None or right.shape != left.shape):
            raise ValueError(f"right must match left {tuple(left.shape)}, got "
                             f"{None if right is None else tuple(right.shape)}")
        want_side = run_side and self.side_stack is not None
        if not (run_sm or want_side):
            return MTOutput(sm=None, side=None)
        left_feat = self.features(self.normalize(left))
        sm = side = None
        if run_sm:
            assert right is not None
            right_feat = self.features(self.normalize(right))
            volume = build_volume(self.cfg.volume, left_feat, right_feat, self.cfg.maxdisp // 4,
                                  self.cfg.volume_groups)
            sm = self.sm_head.regress(self.sm_stack(volume), hw)
        if want_side:
            assert self.side_stack is not None and self.side_head is not None
            side = self.side_head.regress(self.side_stack(left_feat), hw)
        return MTOutput(sm=sm, side=side)


__all__ = ["MTTWSMNet", "MTTWSMNetConfig", "PROFILES"]
