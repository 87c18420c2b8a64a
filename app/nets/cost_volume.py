"""Cost volumes over horizontal shifts: left pixel x is compared with right pixel x - d.

Both take left/right features (B, C, h, w) and a number of shifts D and return (B, C', h, w, D);
entries with x < d (no right pixel) are zero, as in PSMNet.

Layout: the disparity axis is *last*, unlike PSMNet's (B, C, D, h, w). The 3x3x3 convs, strides and
transposed convs are the same along every axis, so the network is the same; the reason is speed:
PyTorch's CPU conv3d falls back to a ~10x slower native kernel at batch 1 when
B * C * size(2) * size(3) <= 20480 (a heuristic written for 2D), which (D/4, h) = (24, 48) at 8-16
channels always hits and (h, w) almost never does. The volumes are also returned in the
``channels_last_3d`` memory format (same shape and values): oneDNN's preferred layout, which makes the
backward pass of narrow (8-16 channel) 3D convs about 2x faster on CPU.

* :func:`concat_volume`: PSMNet's concatenation, C' = 2C. Learns any matching function, costs 2C
  channels in every 3D conv after it.
* :func:`groupwise_correlation_volume`: GwcNet's group-wise correlation, C' = groups: the mean of the
  product over each group of C/groups channels. A far cheaper input to the 3D convs (our CPU profile).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def _check(left: Tensor, right: Tensor, num_shifts: int) -> None:
    if left.shape != right.shape or left.dim() != 4:
        raise ValueError(f"left/right features must be equal (B, C, h, w), got {tuple(left.shape)} "
                         f"and {tuple(right.shape)}")
    if num_shifts < 1:
        raise ValueError("num_shifts must be >= 1")


def _stack_shifts(per_shift: list[Tensor], num_shifts: int) -> Tensor:
    """Maps (B, C', h, w - d) for d = 0, 1, ... -> (B, C', h, w, D), each left-padded with d zeros
    (x < d has no partner); shifts the list does not reach (d >= w) are all zero."""
    maps = [F.pad(t, (d, 0)) for d, t in enumerate(per_shift)]
    maps += [torch.zeros_like(maps[0])] * (num_shifts - len(maps))
    return torch.stack(maps, dim=-1).contiguous(memory_format=torch.channels_last_3d)


# Both volumes are built as a stack of per-shift maps rather than by slice writes into a zero volume
# or by one broadcast product over an unfolded right image: with autograd on CPU, slice writes copy
# every slice again in the backward pass and the unfolded product materialises a (B, C, h, w, D)
# tensor; the stack's forward + backward measured about 2x faster than either.


def concat_volume(left: Tensor, right: Tensor, num_shifts: int) -> Tensor:
    """(B, C, h, w) x2 -> (B, 2C, h, w, D): channels [:C] left, [C:] the right shifted by d."""
    _check(left, right, num_shifts)
    w = left.shape[-1]
    return _stack_shifts([torch.cat([left[..., d:], right[..., : w - d]], dim=1)
                          for d in range(min(num_shifts, w))], num_shifts)


def groupwise_correlation_volume(left: Tensor, right: Tensor, num_shifts: int, groups: int) -> Tensor:
    """(B, C, h, w) x2 -> (B, groups, h, w, D): mean over each channel group of left * shifted right."""
    _check(left, right, num_shifts)
    b, c, h, w = left.shape
    if groups < 1 or c % groups:
        raise ValueError(f"{c} channels do not split into {groups} groups")
    lg = left.reshape(b, groups, c // groups, h, w)
    rg = right.reshape(b, groups, c // groups, h, w)
    return _stack_shifts([(lg[..., d:] * rg[..., : w - d]).mean(dim=2) for d in range(min(num_shifts, w))],
                         num_shifts)


VOLUMES = ("concat", "gwc")


def build_volume(kind: str, left: Tensor, right: Tensor, num_shifts: int, groups: int) -> Tensor:
    """Dispatch on the config's ``volume`` name (``"concat"`` or ``"gwc"``)."""
    if kind == "concat":
        return concat_volume(left, right, num_shifts)
    if kind == "gwc":
        return groupwise_correlation_volume(left, right, num_shifts, groups)
    raise ValueError(f"unknown cost volume {kind!r}; expected one of {VOLUMES}")


def volume_channels(kind: str, feature_channels: int, groups: int) -> int:
    """Channel count C' of the volume built from ``feature_channels``-channel features."""
    return 2 * feature_channels if kind == "concat" else groups


__all__ = ["concat_volume", "groupwise_correlation_volume", "build_volume", "volume_channels", "VOLUMES"]
