"""The focus point and the disparity map the renderer trusts: parameter checks and the paper's focus
post-processing (TW-SMNet, Algorithm 1). Filling invalid pixels is
:func:`app.geometry.resample.fill_invalid_nearest`.

Disparity maps are float32 (H, W) in pixels, larger = nearer; NaN or +-inf mark invalid pixels.
Focus points are (x, y) in image pixels, x along the width.
"""

from __future__ import annotations

import math
from numbers import Real

import cv2
import numpy as np

from app.errors import InvalidInput

# Algorithm 1, step 1: a pixel is foreground when its disparity is within these factors of d(focus).
BAND_LOW = 0.7
BAND_HIGH = 1.3


def check_disparity(disparity: np.ndarray) -> np.ndarray:
    """The map as float32 (H, W) with NaN for every invalid (non-finite) pixel.

    Raises InvalidInput if it is not a 2-D numeric array or holds no valid pixel.
    """
    d = np.asarray(disparity)
    if d.ndim != 2 or not np.issubdtype(d.dtype, np.number) or d.size == 0:
        raise InvalidInput(f"disparity must be a non-empty (H, W) numeric array, got shape {d.shape} "
                           f"and dtype {d.dtype}")
    d = d.astype(np.float32)          # always a copy: callers' maps are never modified
    d[~np.isfinite(d)] = np.nan
    if np.isnan(d).all():
        raise InvalidInput("the disparity map has no valid pixel")
    return d


def check_focus_xy(focus_xy: object, hw: tuple[int, int]) -> tuple[int, int]:
    """The focus point rounded to the nearest pixel, as integer (x, y).

    Args:
        focus_xy: (x, y) in pixels, ints or floats, with 0 <= x <= W - 1 and 0 <= y <= H - 1.
        hw: the image's (H, W).
    Raises:
        InvalidInput if it is not two finite numbers or lies off the image; the message gives the
        valid range.
    """
    h, w = hw
    try:
        x, y = focus_xy  # type: ignore[misc]
    except (TypeError, ValueError):
        raise InvalidInput(f"focus_xy must be a pair (x, y), got {focus_xy!r}") from None
    for v in (x, y):
        if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v):
            raise InvalidInput(f"focus_xy must be two finite numbers, got {focus_xy!r}")
    if not (0 <= x <= w - 1 and 0 <= y <= h - 1):
        raise InvalidInput(f"focus point ({x}, {y}) is off the image: x must be in [0, {w - 1}] and "
                           f"y in [0, {h - 1}] for a {w}x{h} image")
    return int(round(float(x))), int(round(float(y)))


def nearest_valid_xy(valid: np.ndarray, x: int, y: int) -> tuple[int, int]:
    """The valid pixel nearest to (x, y) (itself when valid), as (x, y).

    Args:
        valid: (H, W) bool, at least one True.
        x, y: a pixel inside the image.
    """
    if valid[y, x]:
        return x, y
    ys, xs = np.nonzero(valid)
    i = int(np.argmin((xs - x) ** 2 + (ys - y) ** 2))
    return int(xs[i]), int(ys[i])


def suppress_disparity(disparity_px: np.ndarray, depth_px: np.ndarray) -> np.ndarray:
    """How Algorithm 1 lowers the disparity of a foreground component that does not hold the focus.

    The paper prints ``d' = d (1 - 2p) / p``, with p the distance (pixels) from the pixel to the nearest
    pixel outside every foreground component. As printed it is negative for every p > 0.5, i.e. for
    every foreground pixel (p >= 1 on the pixel grid), so it cannot be what was run. We use

        ``d' = d / (1 + 2 p)``

    which keeps the printed symbols and the stated intent: it is smooth and strictly decreasing in p,
    so pixels deeper inside a false-foreground region are suppressed more; it stays between 0 and d
    (a lower disparity is farther away, so the region is pushed towards the background, never in
    front of the camera or behind infinity); and since p >= 1 it divides by at least 3, which takes
    every pixel of the region out of the in-focus band (at most 1.3 / 3 = 0.43 of d(focus), below 0.7).

    Args:
        disparity_px: disparity in pixels, any shape.
        depth_px: p, same shape, distance in pixels (>= 0).
    Returns:
        float32 suppressed disparity, same shape.
    """
    return (np.asarray(disparity_px, np.float32) / (1.0 + 2.0 * np.asarray(depth_px, np.float32)))


def postprocess_for_focus(disparity: np.ndarray, focus_xy: object) -> np.ndarray:
    """The paper's post-processing of a disparity map before bokeh (TW-SMNet, Algorithm 1).

    Pixels whose disparity lies within [0.7, 1.3] x d(focus) form the foreground band. The band's
    8-connected component that holds the focus point is kept; every other band component is taken as
    a false foreground (in the paper: wrongly estimated sky) and its disparities are lowered by
    :func:`suppress_disparity` according to their distance to the nearest non-band pixel. Everything
    outside the band is unchanged.

    Args:
        disparity: (H, W) disparity in pixels, larger = nearer; non-finite = invalid (never in the
            band, and returned as NaN).
        focus_xy: (x, y) in pixels; a focus on an invalid pixel uses the nearest valid one.
    Returns:
        float32 (H, W) post-processed disparity.
    Raises:
        InvalidInput for an off-image focus or a map with no valid pixel.
    """
    d = check_disparity(disparity)
    valid = ~np.isnan(d)
    fx, fy = nearest_valid_xy(valid, *check_focus_xy(focus_xy, d.shape))
    d_focus = float(d[fy, fx])
    # Sorted so that the band is still an interval for a (noisy) negative focus disparity.
    lo, hi = sorted((BAND_LOW * d_focus, BAND_HIGH * d_focus))
    with np.errstate(invalid="ignore"):
        band = valid & (d >= lo) & (d <= hi)
    band_u8 = band.astype(np.uint8)
    _, labels = cv2.connectedComponents(band_u8, connectivity=8)
    others = band & (labels != labels[fy, fx])
    if others.any():
        p = cv2.distanceTransform(band_u8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        d[others] = suppress_disparity(d[others], p[others])
    return d
