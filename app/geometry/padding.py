"""Pad an image tensor to a network's size multiple and crop it back exactly."""

from __future__ import annotations

import torch
import torch.nn.functional as F


class InputPadder:
    """Pads (*, H, W) tensors at the bottom and right to multiples of ``multiple``.

    Unlike PSMNet's test script, :meth:`unpad` uses explicit end indices, so it is exact also when no
    padding was added (``x[..., :-0]`` would be empty).
    """

    def __init__(self, hw: tuple[int, int], multiple: int = 16, mode: str = "replicate") -> None:
        if multiple < 1:
            raise ValueError("multiple must be >= 1")
        self.h, self.w = int(hw[0]), int(hw[1])
        self.pad_h = (-self.h) % multiple
        self.pad_w = (-self.w) % multiple
        self.mode = mode

    @property
    def padded_hw(self) -> tuple[int, int]:
        return self.h + self.pad_h, self.w + self.pad_w

    def pad(self, *xs: torch.Tensor) -> list[torch.Tensor]:
        out = []
        for x in xs:
            if x.shape[-2:] != (self.h, self.w):
                raise ValueError(f"expected (*, {self.h}, {self.w}), got {tuple(x.shape)}")
            if self.pad_h or self.pad_w:
                mode = self.mode if x.dim() >= 3 else "constant"
                x = F.pad(x, (0, self.pad_w, 0, self.pad_h), mode=mode)
            out.append(x)
        return out

    def unpad(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., : self.h, : self.w]
