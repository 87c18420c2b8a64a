"""Training losses of the paper (Sec. III) and a smooth surrogate of the D1 metric.

Conventions: ``pred`` and ``gt`` are (B, H, W) disparities in input pixels. A pixel is *labelled* when
``gt`` is finite, ``0 < gt < maxdisp`` (when a ``maxdisp`` is given) and ``valid`` (when given) is
true there. Every loss is a mean over labelled pixels (the paper's 1/N over N labelled pixels); a batch
without labelled pixels gives a zero that still carries the graph, so ``backward()`` never fails.

* :func:`huber`: the paper's robust regression loss H_1 (delta = 1 px).
* :func:`d1_surrogate`: a smooth stand-in for the KITTI D1 outlier rate. A pixel is a D1 outlier when
  ``|e| > 3 px`` AND ``|e| > 5 % of gt``, i.e. when ``|e| > t = max(3, 0.05 gt)``; the surrogate is
  ``sigmoid((|e| - t) / tau)``, in [0, 1], equal to 0.5 at the threshold, and its mean tends to the D1
  fraction as tau -> 0. It pushes hardest on pixels *near* the threshold and saturates on gross errors
  (their gradient vanishes), which is why it is meant to be added to Huber rather than used alone:
  Huber keeps pulling far-off pixels in, the surrogate spends the capacity on flipping pixels to
  "correct" as the metric counts them.
* :func:`output_loss`: one network output: the intermediate estimates weighted (PSMNet's 0.5/0.7/1.0
  for three hourglasses, equal weights for another count), each scored by ``kind``:
  "huber" (the paper) or "huber_d1" (Huber + ``d1_weight`` x surrogate).
* :func:`multitask_loss`: MT-TW-SMNet's L = L_SM + alpha L_SIDE (paper Eq. 5, alpha = 1).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from app.nets.outputs import MTOutput, NetOutput

HUBER_DELTA = 1.0
PSMNET_WEIGHTS = (0.5, 0.7, 1.0)
D1_ABS_PX = 3.0      # KITTI 2015 D1 thresholds, as app.evaluation.metrics
D1_REL = 0.05
D1_TAU_PX = 1.0
LOSS_KINDS = ("huber", "huber_d1")


def labelled_mask(gt: Tensor, valid: Tensor | None = None, maxdisp: float | None = None) -> Tensor:
    """(B, H, W) bool: finite gt, gt > 0, gt < maxdisp (if given), and ``valid`` (if given).

    ``valid`` may be bool or {0, 1} float, (B, H, W) or (B, 1, H, W).
    """
    mask = torch.isfinite(gt) & (gt > 0)
    if maxdisp is not None:
        mask &= gt < maxdisp
    if valid is not None:
        valid = valid[:, 0] if valid.dim() == gt.dim() + 1 else valid
        if valid.shape != gt.shape:
            raise ValueError(f"valid {tuple(valid.shape)} does not match gt {tuple(gt.shape)}")
        mask &= valid.bool()
    return mask


def _masked_mean(per_pixel: Tensor, mask: Tensor) -> Tensor:
    if not bool(mask.any()):
        return per_pixel.sum() * 0.0  # zero, but backward() still reaches the network
    return per_pixel[mask].mean()


def _check(pred: Tensor, gt: Tensor, mask: Tensor) -> None:
    if pred.shape != gt.shape or mask.shape != gt.shape:
        raise ValueError(f"pred {tuple(pred.shape)}, gt {tuple(gt.shape)} and mask {tuple(mask.shape)} "
                         "must all be (B, H, W)")


def _safe_gt(gt: Tensor, mask: Tensor) -> Tensor:
    # Unlabelled gt may be NaN/inf; NaN * 0 is still NaN in a gradient, so replace it before any arithmetic.
    return torch.where(mask, gt, torch.zeros_like(gt))


def huber(pred: Tensor, gt: Tensor, mask: Tensor, delta: float = HUBER_DELTA) -> Tensor:
    """Mean Huber loss H_delta(pred - gt) over ``mask`` (B, H, W); scalar in px-ish units (>= 0)."""
    _check(pred, gt, mask)
    per_pixel = F.huber_loss(pred, _safe_gt(gt, mask), reduction="none", delta=delta)
    return _masked_mean(per_pixel, mask)


def d1_surrogate(pred: Tensor, gt: Tensor, mask: Tensor, tau: float = D1_TAU_PX) -> Tensor:
    """Mean of sigmoid((|pred - gt| - max(3, 0.05 gt)) / tau) over ``mask``; scalar in [0, 1].

    tau (px) sets the width of the soft step: smaller is closer to the D1 indicator but gives
    gradient to fewer pixels.
    """
    _check(pred, gt, mask)
    if tau <= 0:
        raise ValueError("tau must be > 0")
    gt = _safe_gt(gt, mask)
    threshold = torch.clamp(D1_REL * gt, min=D1_ABS_PX)
    per_pixel = torch.sigmoid(((pred - gt).abs() - threshold) / tau)
    return _masked_mean(per_pixel, mask)


def intermediate_weights(n: int, weights: Sequence[float] = PSMNET_WEIGHTS) -> tuple[float, ...]:
    """Weights of ``n`` intermediate estimates: ``weights`` if it has n entries, else n ones."""
    if n < 1:
        raise ValueError("need at least one estimate")
    return tuple(float(w) for w in weights) if len(weights) == n else (1.0,) * n


def pixel_loss(pred: Tensor, gt: Tensor, mask: Tensor, kind: str = "huber", d1_weight: float = 1.0,
               tau: float = D1_TAU_PX) -> Tensor:
    """One estimate's loss: "huber", or "huber_d1" = Huber + d1_weight x D1 surrogate."""
    if kind not in LOSS_KINDS:
        raise ValueError(f"unknown loss kind {kind!r}; expected one of {LOSS_KINDS}")
    loss = huber(pred, gt, mask)
    if kind == "huber_d1":
        loss = loss + d1_weight * d1_surrogate(pred, gt, mask, tau)
    return loss


def output_loss(out: NetOutput, gt: Tensor, valid: Tensor | None = None, *, maxdisp: float | None = None,
                kind: str = "huber", d1_weight: float = 1.0, weights: Sequence[float] = PSMNET_WEIGHTS,
                tau: float = D1_TAU_PX, scale: Tensor | None = None) -> Tensor:
    """Weighted sum over ``out.intermediates`` of :func:`pixel_loss` against gt (B, H, W) px.

    ``maxdisp`` (the network's ``cfg.maxdisp``) drops gt beyond the range the network can express;
    None keeps all positive finite gt. ``scale`` (B, 1, 1), full-size pixels per working pixel, measures
    the loss in the full-size photo's pixels, where D1's 3-px threshold is taken: on a working grid 3x
    smaller than the photo the same threshold would be a 9-px one.
    """
    mask = labelled_mask(gt, valid, maxdisp)
    ws = intermediate_weights(len(out.intermediates), weights)
    k = 1.0 if scale is None else scale
    return sum((w * pixel_loss(est * k, gt * k, mask, kind, d1_weight, tau)
                for w, est in zip(ws, out.intermediates)), start=gt.new_zeros(()))


def multitask_loss(out: MTOutput, gt: Tensor, valid: Tensor | None = None, *, alpha: float = 1.0,
                   **kwargs: object) -> Tensor:
    """L = L_SM + alpha L_SIDE (paper Eq. 5); a branch that is None is left out. kwargs: output_loss's."""
    if out.sm is None and out.side is None:
        raise ValueError("MTOutput has neither branch")
    loss = gt.new_zeros(())
    if out.sm is not None:
        loss = loss + output_loss(out.sm, gt, valid, **kwargs)  # type: ignore[arg-type]
    if out.side is not None:
        loss = loss + alpha * output_loss(out.side, gt, valid, **kwargs)  # type: ignore[arg-type]
    return loss


__all__ = ["HUBER_DELTA", "PSMNET_WEIGHTS", "LOSS_KINDS", "labelled_mask", "huber", "d1_surrogate",
           "intermediate_weights", "pixel_loss", "output_loss", "multitask_loss"]
