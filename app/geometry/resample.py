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


def fill_invalid_nearest(disparity: np.ndarray) -> np.ndarray:
    """Each NaN pixel takes the disparity of its nearest valid pixel.

    Nearest-neighbour filling (not interpolation) keeps depth edges as steps, so a hole next to a
    foreground object is filled by either the object or the background, never by a depth in between
    that would get a blur of its own.

    Args:
        disparity: float32 (H, W), NaN = invalid, at least one valid pixel.
    Returns:
        float32 (H, W) with no NaN; valid pixels unchanged.
    """
    invalid = np.isnan(disparity)
    if not invalid.any():
        return disparity.copy()
    # cv2 measures from non-zero pixels to the nearest zero pixel; DIST_LABEL_PIXEL gives every valid
    # (zero) pixel its own label and every pixel the label of its nearest valid one.
    _, labels = cv2.distanceTransformWithLabels(invalid.astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    value_of_label = np.zeros(int(labels.max()) + 1, np.float32)
    value_of_label[labels[~invalid]] = disparity[~invalid]
    return value_of_label[labels]
