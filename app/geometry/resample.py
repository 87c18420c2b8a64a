"""Resampling of disparity maps that may hold NaN (invalid) pixels."""

from __future__ import annotations

import cv2
import numpy as np


def resize_map(values: np.ndarray, hw: tuple[int, int], min_support: float = 0.5) -> np.ndarray:
    """Resize a float (H, W) map with NaN holes to ``hw`` = (h, w) without smearing the holes.

    Valid pixels are averaged with validity weights (area averaging when shrinking, bilinear when
    enlarging); an output pixel is NaN when less than ``min_support`` of its support is valid. Values
    are NOT rescaled: a disparity in pixels must be multiplied by the width ratio by the caller.
    """
    d = np.asarray(values, np.float32)
    h, w = int(hw[0]), int(hw[1])
    if d.shape == (h, w):
        return d.copy()
    valid = np.isfinite(d)
    interp = cv2.INTER_AREA if (h < d.shape[0] and w < d.shape[1]) else cv2.INTER_LINEAR
    if valid.all():
        return cv2.resize(d, (w, h), interpolation=interp)
    num = cv2.resize(np.where(valid, d, 0).astype(np.float32), (w, h), interpolation=interp)
    den = cv2.resize(valid.astype(np.float32), (w, h), interpolation=interp)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den >= min_support, num / np.maximum(den, 1e-6), np.nan).astype(np.float32)
