"""Which wide (left) pixels the right camera cannot see, because nearer geometry hides them.

The mask is about geometry only: it does not include pixels that merely fall outside the tele
camera's narrower field of view (that is :meth:`TeleWideRig.tele_mask`) or outside the right image.
Disparities are (H, W) float wide pixels, NaN invalid; a left pixel x matches right position x - d.
"""

from __future__ import annotations

import numpy as np


def occlusion_from_right_view(disparity: np.ndarray, right_disparity: np.ndarray, pad_px: int,
                              tol_px: float = 0.5, rel_tol: float = 0.01) -> np.ndarray:
    """Occlusion from a rendered right view (exact up to pixel sampling).

    Args:
        disparity: (H, W) left-view disparity, NaN invalid.
        right_disparity: (H, W + pad_px) disparity of what a right camera with the left's intrinsics
            sees, whose column ``c`` is right-image coordinate ``c - pad_px``; 0 or NaN where nothing.
        pad_px: extra columns on the left of the right view, so that ``x - d >= -pad_px``.
    Returns:
        (H, W) bool, True where the right camera sees something nearer (disparity larger by more than
        ``tol_px + rel_tol * d``) at both pixels around ``x - d``.
    """
    H, W = disparity.shape
    if right_disparity.shape != (H, W + pad_px):
        raise ValueError(f"right view is {right_disparity.shape}, expected {(H, W + pad_px)}")
    valid = np.isfinite(disparity)
    d = np.where(valid, disparity, 0).astype(np.float32)
    xr = np.arange(W, dtype=np.float32)[None, :] - d + pad_px
    lo = np.clip(np.floor(xr).astype(np.intp), 0, W + pad_px - 1)
    hi = np.clip(lo + 1, 0, W + pad_px - 1)
    rows = np.arange(H)[:, None]
    dr = np.nan_to_num(right_disparity, nan=0.0)
    # A plane's disparity varies smoothly; only a clearly nearer surface on both neighbours counts,
    # so pixels at an occluder's edge are not flagged by interpolation.
    nearer = np.minimum(dr[rows, lo], dr[rows, hi]) > d + tol_px + rel_tol * d
    return valid & nearer & (xr >= 0)


def occlusion_from_disparity(disparity: np.ndarray, tol_px: float = 0.5) -> np.ndarray:
    """Occlusion estimated from a dense left disparity map alone (for real datasets).

    Left pixel x lands at r(x) = x - d(x) in the right image; if some pixel further right lands at or
    left of r(x) - tol, it is nearer (it overtook x) and hides x. A right-to-left running minimum of
    r per row makes this O(H W).

    Returns (H, W) bool; invalid pixels are never occluded (and never occlude).
    """
    d = np.asarray(disparity, np.float32)
    valid = np.isfinite(d)
    H, W = d.shape
    r = np.where(valid, np.arange(W, dtype=np.float32)[None, :] - np.where(valid, d, 0), np.inf)
    suffix = np.minimum.accumulate(r[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([suffix[:, 1:], np.full((H, 1), np.inf, np.float32)], axis=1)
    return valid & (right_min < r - tol_px)
