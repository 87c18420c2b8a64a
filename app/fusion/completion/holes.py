"""Hole closing: the holes of a centre estimate inside the tele FOV take a valid value of their row (in a
street, bounded by their column)."""

from __future__ import annotations

import numpy as np

from app.fusion.completion.rows import _background_in_rows, _nearest_in_rows
from app.geometry import TeleWideRig


def fill_centre_holes(centre: np.ndarray, confidence: np.ndarray, rig: TeleWideRig,
                      decay_px: float = 50.0, background: bool = False,
                      strip: np.ndarray | None = None,
                      column_background: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Close the holes of a centre estimate inside the tele FOV with a valid value of their row.

    Most of SGBM's holes are occlusions beside a near object and the strip along the FOV's left edge whose
    match leaves the tele image; both are continued better by their row's neighbour than by the geodesic
    fill or the planes (real train split: KITTI D1-cen 6.15 against 6.89 %), and in a street the strip
    better still by the street side (``strip``: 5.94 against 6.12 %).
    ``background`` takes the farther of the two neighbours instead of the nearer one where a hole has
    both: an occluded pixel belongs to the surface behind the object that hides it. ``strip`` (from
    :func:`street_strip`), where finite, replaces the row's neighbour over the strip left of the row's
    first match. Rows of the FOV with no valid value are left NaN for the completion method.
    ``column_background`` (in a street, ``CompletionConfig.centre_holes='background_column'``): then
    :func:`close_by_column`.

    Args:
        centre: (H, W) disparity, wide px, NaN = no estimate; confidence: (H, W) in [0, 1].
        strip: optional (H, W) values for the holes left of their row's first match, NaN = no value.
    Returns:
        (centre float32 (H, W) with the FOV's holes closed; confidence float32 (H, W): the source pixel's
         times exp(-distance / decay_px)).
    """
    x0, y0, x1, y1 = rig.tele_rect
    d = centre[y0:y1, x0:x1]
    col, dist = _background_in_rows(d) if background else _nearest_in_rows(np.isfinite(d))
    reach = col >= 0
    rows = np.broadcast_to(np.arange(d.shape[0])[:, None], d.shape)
    src = np.where(reach, col, 0)
    out_d, out_c = centre.astype(np.float32).copy(), confidence.astype(np.float32).copy()
    filled = np.where(reach, d[rows, src], np.nan)
    filled_c = np.where(reach, confidence[y0:y1, x0:x1][rows, src] * np.exp(-dist / decay_px), 0)
    if strip is not None:
        continued = strip[y0:y1, x0:x1]
        filled = np.where(_hidden(d) & np.isfinite(continued), continued, filled)
    out_d[y0:y1, x0:x1] = filled
    out_c[y0:y1, x0:x1] = filled_c
    if column_background:
        return close_by_column(centre, confidence, rig, out_d, out_c, decay_px)
    return out_d, out_c


def close_by_column(centre: np.ndarray, confidence: np.ndarray, rig: TeleWideRig, closed: np.ndarray,
                    closed_confidence: np.ndarray, decay_px: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """``fill_centre_holes(..., column_background=True)`` from that function's answer without it
    (``closed``, ``closed_confidence``), so a caller that needs both computes the rows once: each hole with
    a match left of it in its row takes its column's background (the farther of its two valid neighbours in
    the column) where that is nearer than what the row gave, with that source's confidence."""
    x0, y0, x1, y1 = rig.tele_rect
    d = centre[y0:y1, x0:x1]
    c = confidence[y0:y1, x0:x1]
    row_value = closed[y0:y1, x0:x1]
    src, dist = (a.T for a in _background_in_rows(np.ascontiguousarray(d.T)))
    cols = np.broadcast_to(np.arange(d.shape[1])[None, :], d.shape)
    above_or_below = np.where(src >= 0, src, 0)
    in_column = np.where(src >= 0, d[above_or_below, cols], np.nan)
    take = ~np.isfinite(d) & ~_hidden(d) & np.isfinite(in_column) & ~(row_value >= in_column)
    out_d, out_c = closed.astype(np.float32).copy(), closed_confidence.astype(np.float32).copy()
    out_d[y0:y1, x0:x1] = np.where(take, in_column, row_value)
    out_c[y0:y1, x0:x1] = np.where(take, c[above_or_below, cols] * np.exp(-dist / decay_px),
                                   closed_confidence[y0:y1, x0:x1])
    return out_d, out_c


def _hidden(d: np.ndarray) -> np.ndarray:
    """The pixels of a FOV crop with no valid pixel left of them in their row."""
    return ~np.logical_or.accumulate(np.isfinite(d), axis=1)
