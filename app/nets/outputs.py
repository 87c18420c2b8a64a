"""Typed network outputs. Their structure is the same in training and in inference: losses read the
intermediates, the service reads ``disparity`` and ``confidence``."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor


@dataclass
class NetOutput:
    """One disparity estimate at the input resolution.

    disparity:     (B, H, W) float, in input pixels; the final estimate.
    intermediates: one (B, H, W) estimate per stacked hourglass, coarse to fine;
                   ``intermediates[-1] is disparity``.
    confidence:    (B, H, W) float in [0, 1]; probability mass of the final bin distribution within
                   one bin of ``disparity``.
    """

    disparity: Tensor
    intermediates: list[Tensor]
    confidence: Tensor


@dataclass
class MTOutput:
    """The two branches of MT-TW-SMNet; a branch that was not run (or does not exist) is ``None``."""

    sm: NetOutput | None
    side: NetOutput | None


def estimates(out: NetOutput | MTOutput) -> list[NetOutput | None]:
    """The estimates of a network's output, in a fixed order (MT-TW-SMNet's branches, sm then side; any
    other network's one estimate), so two outputs of the same network can be compared estimate by estimate."""
    return [out.sm, out.side] if isinstance(out, MTOutput) else [out]
