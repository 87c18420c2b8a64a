"""The row fill, the baseline: every pixel without a centre value takes the nearest valid value in its row."""

from __future__ import annotations

import numpy as np

from app.fusion.completion.maps import _check_centre, _keep_centre
from app.geometry import TeleWideRig


def _row_neighbours(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Columns of the nearest valid pixel left and right of each pixel in its row (-1 where there is none)
    and their distances (inf where there is none)."""
    h, w = valid.shape
    # int32 columns and float32 distances (exact for any image width): half the memory traffic of the
    # default int64/float64, and this runs several times per request over the tele FOV
    cols = np.broadcast_to(np.arange(w, dtype=np.int32), (h, w))
    left = np.maximum.accumulate(np.where(valid, cols, np.int32(-1)), axis=1)
    right = np.minimum.accumulate(np.where(valid, cols, np.int32(w))[:, ::-1], axis=1)[:, ::-1]
    inf = np.float32(np.inf)
    dist_l = np.where(left >= 0, (cols - left).astype(np.float32), inf)
    dist_r = np.where(right < w, (right - cols).astype(np.float32), inf)
    return left, np.where(right < w, right, np.int32(-1)), dist_l, dist_r


def _nearest_in_rows(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column of the nearest valid pixel in each pixel's row and its distance; (-1, inf) in empty rows."""
    left, right, dist_l, dist_r = _row_neighbours(valid)
    return np.where(dist_l <= dist_r, left, right), np.minimum(dist_l, dist_r)


def _background_in_rows(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column of the farther (smaller-disparity) of the two valid neighbours in each pixel's row, or the
    only one there is, and its distance; (-1, inf) in empty rows."""
    rows = np.arange(d.shape[0])[:, None]
    left, right, dist_l, dist_r = _row_neighbours(np.isfinite(d))
    both = (left >= 0) & (right >= 0)
    take_left = np.where(both, d[rows, np.maximum(left, 0)] <= d[rows, np.maximum(right, 0)], left >= 0)
    return np.where(take_left, left, right), np.where(take_left, dist_l, dist_r)


def _nearest_good_row(good: np.ndarray) -> np.ndarray:
    """For each row, the nearest row index where ``good`` (a (H,) bool with at least one True) holds."""
    rows = np.arange(len(good))
    good_rows = np.flatnonzero(good)
    pos = np.searchsorted(good_rows, rows)
    after = good_rows[np.minimum(pos, len(good_rows) - 1)]
    before = good_rows[np.maximum(pos - 1, 0)]
    return np.where(np.abs(rows - before) <= np.abs(after - rows), before, after)


def row_fill(centre: np.ndarray, rig: TeleWideRig, confidence: np.ndarray | None = None,
             decay_px: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """Fill every pixel without a centre value with the nearest valid value in its row.

    Rows with no valid value (above and below the tele FOV) copy the filled row nearest to them.

    Args:
        centre: (H, W) disparity, wide px, NaN = no estimate; (H, W) = rig.wide_hw.
        confidence: (H, W) in [0, 1] or None (1 wherever ``centre`` is finite).
        decay_px: filled confidence = source confidence * exp(-distance / decay_px).
    Returns:
        (filled float32 (H, W), finite everywhere if any centre value exists, else all NaN;
         confidence float32 (H, W)).
    """
    d, c = _check_centre(centre, confidence, rig)
    valid = np.isfinite(d)
    h, w = d.shape
    if not valid.any():
        return np.full((h, w), np.nan, np.float32), np.zeros((h, w), np.float32)
    col, dist = _nearest_in_rows(valid)
    src_row = _nearest_good_row(valid.any(axis=1))
    rows = src_row[:, None]
    cols = col[src_row]
    dist = dist[src_row] + np.abs(np.arange(h) - src_row)[:, None]
    filled = d[rows, cols]
    conf = c[rows, cols] * np.exp(-dist / decay_px)
    return _keep_centre(d, c, filled, conf)
