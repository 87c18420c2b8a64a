"""Disparity (wide pixels) to depth (metres) and back: z = f * B / d."""

from __future__ import annotations

import math

import numpy as np


def _check_camera(focal_px: float, baseline_m: float) -> None:
    for name, v in (("focal_px", focal_px), ("baseline_m", baseline_m)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive finite number, got {v!r}")


def disparity_to_depth_m(disparity_px: np.ndarray, focal_px: float, baseline_m: float) -> np.ndarray:
    """Depth in metres from disparity in wide pixels.

    Args:
        disparity_px: (*, H, W) float, wide pixels; NaN or <= 0 means invalid.
        focal_px: the wide camera's focal length in wide pixels.
        baseline_m: distance between the two camera centres in metres.
    Returns:
        float32 depth in metres, NaN where the disparity is invalid.
    """
    _check_camera(focal_px, baseline_m)
    d = np.asarray(disparity_px, np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(d > 0, (focal_px * baseline_m) / d, np.nan)
    return z.astype(np.float32)


def depth_m_to_disparity(depth_m: np.ndarray, focal_px: float, baseline_m: float) -> np.ndarray:
    """Disparity in wide pixels from depth in metres (the inverse of :func:`disparity_to_depth_m`)."""
    _check_camera(focal_px, baseline_m)
    z = np.asarray(depth_m, np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(z > 0, (focal_px * baseline_m) / z, np.nan)
    return d.astype(np.float32)
