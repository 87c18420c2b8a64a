"""Input checks and the normalisation the networks apply to their own inputs.

The networks take images as float RGB in [0, 1] and disparities in pixels, and normalise inside, so a
model's preprocessing (mean/std, max disparity) travels with its config and weights instead of being
re-implemented by every caller.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class ImageNormalize(nn.Module):
    """(B, 3, H, W) RGB in [0, 1] -> (x - mean) / std per channel.

    mean/std are non-persistent buffers: they come from the config, follow ``.to(device)``, and are not
    duplicated in the state dict.
    """

    mean: Tensor
    std: Tensor

    def __init__(self, mean: Sequence[float], std: Sequence[float]) -> None:
        super().__init__()
        if len(mean) != 3 or len(std) != 3 or min(std) <= 0:
            raise ValueError("mean and std need 3 values, std > 0")
        for name, values in (("mean", mean), ("std", std)):
            self.register_buffer(name, torch.tensor(values, dtype=torch.float32).view(1, 3, 1, 1),
                                 persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std


def check_image(x: Tensor, multiple: int, name: str = "image") -> tuple[int, int]:
    """Check x is (B, 3, H, W) with H, W multiples of ``multiple``; return (H, W)."""
    if x.dim() != 4 or x.shape[1] != 3:
        raise ValueError(f"{name} must be (B, 3, H, W), got {tuple(x.shape)}")
    h, w = x.shape[-2], x.shape[-1]
    if h % multiple or w % multiple:
        raise ValueError(f"{name} is {h}x{w} (HxW); both must be multiples of {multiple} "
                         "(pad with app.geometry.InputPadder)")
    return h, w


def as_map(x: Tensor, like: Tensor, name: str) -> Tensor:
    """A per-pixel map as (B, H, W), matching the batch and size of ``like`` (B, C, H, W).

    Accepts (B, H, W) or (B, 1, H, W) (the training tasks keep a channel axis); anything else raises.
    """
    if x.dim() == 4 and x.shape[1] == 1:
        x = x[:, 0]
    if x.dim() != 3 or x.shape[0] != like.shape[0] or x.shape[-2:] != like.shape[-2:]:
        raise ValueError(f"{name} must be (B, H, W) or (B, 1, H, W) with (B, H, W) = "
                         f"({like.shape[0]}, {like.shape[-2]}, {like.shape[-1]}), got {tuple(x.shape)}")
    return x


def disparity_channel(disparity: Tensor, maxdisp: float) -> Tensor:
    """(B, H, W) pixels -> (B, 1, H, W) in units of ``maxdisp``; non-finite (no estimate) -> 0.

    Dividing by maxdisp puts disparity inputs in about [0, 1], the scale of the normalised image.
    """
    return torch.nan_to_num(disparity, nan=0.0, posinf=0.0, neginf=0.0).unsqueeze(1) / maxdisp


def finite_or_zero(disparity: Tensor) -> Tensor:
    """(B, H, W) with non-finite values replaced by 0 (used for residual offsets)."""
    return torch.nan_to_num(disparity, nan=0.0, posinf=0.0, neginf=0.0)
