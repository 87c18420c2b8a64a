"""The working grid the networks run on: the wide image resized to a fixed width, and disparity maps
converted to that grid's pixels.

The predictor feeds every network through these functions, and the training cache prepares its samples
through them too (``render: full`` in the data config), so a model sees at training exactly the
resampling it meets at inference.
"""

from __future__ import annotations

import cv2
import numpy as np

from app.geometry.resample import resize_map


def work_hw(wide_hw: tuple[int, int], work_width: int) -> tuple[int, int]:
    """(h, w) of the working grid of a wide image of ``wide_hw``; the wide size itself when
    ``work_width`` <= 0 (no resizing)."""
    H, W = int(wide_hw[0]), int(wide_hw[1])
    if work_width <= 0:
        return H, W
    return max(8, round(H * work_width / W)), int(work_width)


def work_scale(wide_hw: tuple[int, int], work_width: int) -> float:
    """Working pixels per wide pixel: disparities in wide px times this are working px."""
    return work_hw(wide_hw, work_width)[1] / wide_hw[1]


def resize_image(image: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """An RGB image resized to ``hw``: area averaging when shrinking (no aliasing), bilinear otherwise."""
    if image.shape[:2] == tuple(hw):
        return image
    interp = cv2.INTER_AREA if hw[1] < image.shape[1] else cv2.INTER_LINEAR
    return cv2.resize(image, (hw[1], hw[0]), interpolation=interp)


def to_work_map(values: np.ndarray, hw: tuple[int, int], scale: float) -> np.ndarray:
    """A dense disparity map (wide px, NaN holes) on the working grid, in working px."""
    return resize_map(values, hw) * np.float32(scale)


def to_work_samples(values: np.ndarray, hw: tuple[int, int], scale: float) -> np.ndarray:
    """Point samples of a disparity map on the working grid (nearest neighbour, so every value is one
    that was measured), in working px; NaN stays NaN."""
    picked = cv2.resize(np.asarray(values, np.float32), (hw[1], hw[0]), interpolation=cv2.INTER_NEAREST)
    return picked * np.float32(scale)
