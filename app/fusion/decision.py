"""Decision selection (paper Sec. V-C): each pixel takes the estimate of the source that is most reliable
there -- the stereo (centre) estimate inside the tele FOV, the single-image/completed (surround) estimate
outside it."""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from app.errors import InvalidInput
from app.geometry import TeleWideRig


class Source(IntEnum):
    """Where a decision-selected pixel came from (values of the ``source`` map)."""

    none = 0      # neither map had a finite value: the output is NaN
    centre = 1
    surround = 2


def _check_map(name: str, a: np.ndarray, rig: TeleWideRig) -> np.ndarray:
    a = np.asarray(a, np.float32)
    if a.shape != tuple(rig.wide_hw):
        raise InvalidInput(f"{name} is {a.shape}, the rig's wide image is {tuple(rig.wide_hw)}")
    return a


def decision_select(centre_map: np.ndarray, surround_map: np.ndarray, rig: TeleWideRig,
                    region: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Merge a centre and a surround disparity map by region.

    Inside the stereo region (the tele FOV unless ``region`` says more: SGBM also matches the band right of
    it, :func:`app.fusion.classical_stereo.stereo_region`) a pixel takes ``centre_map`` where it is finite
    and falls back to ``surround_map`` where the centre has no estimate (SGBM holes, occlusions); outside
    it takes ``surround_map``.

    Args:
        centre_map: (H, W) float disparity, wide pixels, NaN = no estimate.
        surround_map: (H, W) float disparity, wide pixels, NaN = no estimate.
        rig: gives the tele FOV; (H, W) = rig.wide_hw.
        region: optional (H, W) bool, where the centre map is measured; the tele FOV by default.
    Returns:
        (merged float32 (H, W) with NaN where neither source has a value,
         source uint8 (H, W) of :class:`Source` values).
    """
    centre = _check_map("centre_map", centre_map, rig)
    surround = _check_map("surround_map", surround_map, rig)
    inside = rig.tele_mask() if region is None else np.asarray(region, bool)
    if inside.shape != tuple(rig.wide_hw):
        raise InvalidInput(f"region is {inside.shape}, the rig's wide image is {tuple(rig.wide_hw)}")
    use_centre = inside & np.isfinite(centre)
    use_surround = ~use_centre & np.isfinite(surround)
    merged = np.where(use_centre, centre, np.where(use_surround, surround, np.nan)).astype(np.float32)
    source = np.full(rig.wide_hw, Source.none, np.uint8)
    source[use_centre] = Source.centre
    source[use_surround] = Source.surround
    return merged, source
