"""Disparity error metrics of the paper's tables: D1 and end-point error (EPE) over all labelled pixels,
the centre (the tele FOV) and the surround.

Conventions:

* ``pred`` and ``gt`` are float (H, W) disparity maps in wide pixels.
* A ground-truth pixel is *labelled* when it is finite and > 0 (KITTI marks missing ground truth with 0,
  Middlebury with inf) and, if given, ``valid`` is True there.
* D1 (KITTI 2015): a labelled pixel is wrong when ``|pred - gt| > 3 px`` AND ``|pred - gt| > 5 % of gt``.
  D1 values are returned in **percent** (0-100), like the paper's tables.
* A labelled pixel whose prediction is NaN/inf (the method gave no estimate there) counts as wrong for D1,
  and for EPE it counts with an error of ``|gt|``, as if the method had predicted 0 disparity (infinitely
  far). Dropping such pixels would reward methods that abstain; the ``density_*`` keys say how much of
  each region had a finite prediction.
* A region without labelled pixels gives NaN for its D1/EPE/density.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.errors import InvalidInput
from app.geometry import TeleWideRig

D1_ABS_PX = 3.0
D1_REL = 0.05
REGIONS = ("all", "cen", "sur")


def labelled_mask(gt: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: where the ground truth is usable (finite, > 0, and ``valid`` if given)."""
    gt = np.asarray(gt, np.float32)
    with np.errstate(invalid="ignore"):
        mask = np.isfinite(gt) & (gt > 0)
    if valid is not None:
        mask &= np.asarray(valid, bool)
    return mask


def pixel_errors(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel absolute error and D1 outlier flag, for pixels where ``gt`` is finite.

    A non-finite prediction gets the error ``|gt|`` and is always an outlier (see the module docstring).

    Returns:
        (abs_err float64 (H, W), wrong bool (H, W)).
    """
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    missing = ~np.isfinite(pred)
    with np.errstate(invalid="ignore"):
        err = np.where(missing, np.abs(gt), np.abs(pred - gt))
        wrong = missing | ((err > D1_ABS_PX) & (err > D1_REL * np.abs(gt)))
    return err, wrong


def region_masks(rig: TeleWideRig) -> dict[str, np.ndarray]:
    """{'all', 'cen', 'sur'} -> (H, W) bool masks of the wide frame."""
    cen = rig.tele_mask()
    return {"all": np.ones(rig.wide_hw, bool), "cen": cen, "sur": ~cen}


@dataclass
class MetricAccumulator:
    """Pixel-weighted D1/EPE over a data set: every labelled pixel of every sample counts once.

    Use :meth:`add` per sample and :meth:`result` at the end; :func:`evaluate_map` is one sample's worth.
    """

    n: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REGIONS, 0))
    n_wrong: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REGIONS, 0))
    n_finite: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REGIONS, 0))
    sum_err: dict[str, float] = field(default_factory=lambda: dict.fromkeys(REGIONS, 0.0))
    samples: int = 0

    def add(self, pred: np.ndarray, gt: np.ndarray, rig: TeleWideRig,
            valid: np.ndarray | None = None) -> None:
        """Add one sample: ``pred``, ``gt`` (and ``valid``) are (H, W) in wide pixels, H, W = rig.wide_hw."""
        for name, a in (("pred", pred), ("gt", gt)) + ((("valid", valid),) if valid is not None else ()):
            if np.shape(a) != tuple(rig.wide_hw):
                raise InvalidInput(f"{name} is {np.shape(a)}, the rig's wide image is {tuple(rig.wide_hw)}")
        lab = labelled_mask(gt, valid)
        err, wrong = pixel_errors(pred, gt)
        finite = np.isfinite(np.asarray(pred, np.float64))
        for region, mask in region_masks(rig).items():
            m = lab & mask
            self.n[region] += int(m.sum())
            self.n_wrong[region] += int(wrong[m].sum())
            self.n_finite[region] += int(finite[m].sum())
            self.sum_err[region] += float(err[m].sum())
        self.samples += 1

    def merge(self, other: MetricAccumulator) -> None:
        """Add another accumulator's counts (for example one computed in a worker process)."""
        for region in REGIONS:
            self.n[region] += other.n[region]
            self.n_wrong[region] += other.n_wrong[region]
            self.n_finite[region] += other.n_finite[region]
            self.sum_err[region] += other.sum_err[region]
        self.samples += other.samples

    def result(self) -> dict[str, float]:
        """d1_{all,cen,sur} (percent), epe_{all,cen,sur} (wide px), density_{...} (fraction with a finite
        prediction), n_{...} (labelled pixels) and ``samples``."""
        out: dict[str, float] = {}
        for region in REGIONS:
            n = self.n[region]
            out[f"d1_{region}"] = 100.0 * self.n_wrong[region] / n if n else float("nan")
            out[f"epe_{region}"] = self.sum_err[region] / n if n else float("nan")
            out[f"density_{region}"] = self.n_finite[region] / n if n else float("nan")
            out[f"n_{region}"] = n
        out["samples"] = self.samples
        return out


def evaluate_map(pred: np.ndarray, gt: np.ndarray, rig: TeleWideRig,
                 valid: np.ndarray | None = None) -> dict[str, float]:
    """D1/EPE of one disparity map over all labelled pixels, the tele FOV and the surround.

    Args:
        pred: (H, W) predicted disparity, wide pixels; NaN where the method has no estimate.
        gt: (H, W) ground-truth disparity, wide pixels; non-finite or <= 0 means unlabelled.
        rig: the tele-wide rig (defines the centre/surround split); H, W = rig.wide_hw.
        valid: optional (H, W) bool, further restricts the labelled pixels (e.g. non-occluded).
    Returns:
        the dict of :meth:`MetricAccumulator.result`.
    """
    acc = MetricAccumulator()
    acc.add(pred, gt, rig, valid)
    return acc.result()
