"""The measured disparity scale of a scene: what anchors every learned stage to the scene's own units.

A network fed disparities (sparse samples, a prior, a stereo map) learns the disparity range of its training
scenes: a street at KITTI's baseline measures 5-100 px, an ETH3D hall or a phone's pair 1-6 px. Fed a
scene far outside that range, it answers in the range it knows. Dividing every disparity input by the
scene's measured scale (relative to the scale the network was trained at) and multiplying its output back
by the same factor makes a 2-px scene and a 100-px scene the same problem to the network, and the answer
scales exactly with the input.
"""

from __future__ import annotations

import numpy as np

from app.geometry import TeleWideRig

# Fewer confident FOV pixels than this and the median says little: no anchoring then.
MIN_SCALE_PIXELS = 64


def measured_scale(disparity: np.ndarray, confidence: np.ndarray | None, rig: TeleWideRig) -> float | None:
    """The median of the confident, finite, positive disparities inside the tele FOV, in the map's pixels
    (wide px), or None when fewer than :data:`MIN_SCALE_PIXELS` such pixels are measured.

    Args:
        disparity: (H, W) float, the stereo estimate (NaN = none); H, W = rig.wide_hw.
        confidence: (H, W) in [0, 1] or None; a pixel counts where it is > 0.
    """
    d = np.asarray(disparity, np.float32)
    if d.shape != tuple(rig.wide_hw):
        raise ValueError(f"disparity is {d.shape}, the rig's wide image is {tuple(rig.wide_hw)}")
    with np.errstate(invalid="ignore"):
        ok = rig.tele_mask() & np.isfinite(d) & (d > 0)
        if confidence is not None:
            ok &= np.asarray(confidence) > 0
    if int(ok.sum()) < MIN_SCALE_PIXELS:
        return None
    return float(np.median(d[ok]))


def anchor_factor(scale_work_px: float | None, reference_px: float | None) -> float:
    """The factor k that brings a scene measured at ``scale_work_px`` (working px) to the ``reference_px``
    a network was trained at: inputs are divided by k, outputs multiplied by it. 1 when either is unknown."""
    if scale_work_px is None or reference_px is None or not np.isfinite(scale_work_px) or scale_work_px <= 0:
        return 1.0
    return float(scale_work_px) / float(reference_px)


# The share of a network's training scenes below the smallest scale it is trusted with: cross-validated on
# 21 December (docs/evaluation.md), auto's street mode with the networks lost to prop on every scene whose
# scale lay below the 5th percentile of the networks' training scenes (ETH3D's courtyards at 1-4 px) and
# gained on the KITTI frames above it.
SCALE_FLOOR_PERCENTILE = 5.0


def scale_floor(scales: list[float]) -> float | None:
    """The smallest scene scale a network is trusted with: the :data:`SCALE_FLOOR_PERCENTILE` th percentile
    of its training scenes' measured scales (working px), None when none is known."""
    finite = [s for s in scales if s is not None and np.isfinite(s)]
    return float(np.percentile(finite, SCALE_FLOOR_PERCENTILE)) if finite else None
