"""Running a pair larger than the working budget: down to the working grid, and the answer back up.

:meth:`app.inference.pipeline.Pipeline.run` calls :func:`to_work_grid` before its stages and
:func:`from_work_grid` after them when a request names a working grid smaller than its wide image
(:func:`app.geometry.working_size.work_hw_for_budget`); a pair at or below the budget never comes here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.fusion.upsampling import UpsampleConfig, upsample_confidence, upsample_disparity
from app.geometry import RigError, TeleWideRig
from app.geometry.rig import ASPECT_TOLERANCE
from app.geometry.work_grid import resize_image
from app.geometry.working_size import rig_on_work_grid
from app.inference.predictor import MapEstimate


@dataclass(frozen=True)
class WorkPair:
    """A pair on its working grid. wide: (h, w, 3) uint8 RGB; tele: (rig.tele_hw, 3) uint8 RGB."""

    wide: np.ndarray
    tele: np.ndarray
    rig: TeleWideRig


def to_work_grid(wide: np.ndarray, tele: np.ndarray, rig: TeleWideRig, work_hw: tuple[int, int]) -> WorkPair:
    """The pair area-averaged down to ``work_hw`` and its rig on that grid (:func:`rig_on_work_grid`).

    Args:
        wide: (H, W, 3) uint8 RGB, (H, W) = rig.wide_hw.
        tele: uint8 RGB at rig.tele_hw, or at any smaller size with its aspect (a JPEG decoded at a
            reduced scale, :func:`app.imaging.decode_image`'s ``min_hw``) that is still at least the
            working tele size.
    """
    rig_w = rig_on_work_grid(rig, work_hw)
    th, tw = tele.shape[:2]
    rh, rw = rig.tele_hw
    if abs((tw / th) / (rw / rh) - 1) > ASPECT_TOLERANCE or th < rig_w.tele_hw[0] or tw < rig_w.tele_hw[1]:
        raise RigError(f"the tele image is {tw}x{th}; the rig expects {rw}x{rh} (or a reduced decode of it of "
                       f"at least {rig_w.tele_hw[1]}x{rig_w.tele_hw[0]})")
    return WorkPair(resize_image(wide, rig_w.wide_hw), resize_image(tele, rig_w.tele_hw), rig_w)


def from_work_grid(estimate: MapEstimate, wide: np.ndarray, config: UpsampleConfig) -> MapEstimate:
    """A working-grid estimate at the size of ``wide`` (:func:`upsample_disparity`, guided by ``wide``), the
    disparity in input wide px."""
    return MapEstimate(upsample_disparity(estimate.disparity, wide, config),
                       upsample_confidence(estimate.confidence, wide.shape[:2]))
