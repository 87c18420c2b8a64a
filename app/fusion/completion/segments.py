"""Segment planes: the surround follows the wide image's own regions.

The band planes and the geodesic fill continue the tele FOV outward as smooth ramps that follow nothing in
the picture: a shelf or a chair that the FOV's edge cuts is not there beside it. A region of the wide image
that looks alike (Felzenszwalb's graph segmentation, ``cv2.ximgproc``) is mostly one surface, so where a
region is measured inside the FOV its plane, fitted to those measurements, is its best guess outside too.
Regions with no or too few measurements keep what the method filled.

The fit is a weighted least-squares plane ``d = a x + b y + c`` per region, solved for all regions at once,
with two Huber reweightings so that SGBM's mismatches on a region's measured part do not tilt it. A plane
fitted to a thin measured strip extrapolates its slope far; its values are held inside the region's measured
range, widened by ``clip``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from app.errors import InvalidInput
from app.geometry import TeleWideRig

FITS = ("plane", "constant")


@dataclass(frozen=True)
class SegmentConfig:
    """Attributes:
        enabled: whether segment planes replace the method's fill where a region is measured.
        k: the segmentation's scale (larger: larger regions); ``sigma`` its pre-smoothing, ``min_size`` its
            smallest region, in pixels of the wide image.
        min_fraction: a region is used when at least this share of its pixels is measured ...
        min_pixels: ... and at least this many.
        fit: 'plane' fits d = a x + b y + c per region; 'constant' the region's median-like weighted mean.
        clip: the region's values are held within [min / clip, max * clip] of its measured disparities.
        huber_px: the reweighting's scale: residuals beyond max(huber_px, 5 % of d) weigh less.
    """

    enabled: bool = False
    k: float = 300.0
    sigma: float = 0.8
    min_size: int = 100
    min_fraction: float = 0.1
    min_pixels: int = 30
    fit: str = "plane"
    clip: float = 1.5
    huber_px: float = 1.0

    def __post_init__(self) -> None:
        if not (self.k > 0 and self.sigma >= 0 and self.min_size >= 1 and 0 <= self.min_fraction <= 1
                and self.min_pixels >= 3 and self.fit in FITS and self.clip >= 1 and self.huber_px > 0):
            raise InvalidInput(f"invalid segment config {self}")


def segment_image(wide: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """(H, W) int32 region labels 0..n-1 of an (H, W, 3) uint8 RGB image."""
    seg = cv2.ximgproc.segmentation.createGraphSegmentation(config.sigma, config.k, config.min_size)
    return seg.processImage(np.ascontiguousarray(wide[..., ::-1])).astype(np.int32)


def _weighted_planes(labels: np.ndarray, x: np.ndarray, y: np.ndarray, d: np.ndarray, w: np.ndarray,
                     n: int, fit: str) -> np.ndarray:
    """(n, 3) plane coefficients (a, b, c) per label from weighted points; rows of labels without points
    are NaN. Coordinates are centred per label so that the 3x3 systems stay well conditioned."""
    sw = np.bincount(labels, w, n)
    with np.errstate(invalid="ignore", divide="ignore"):
        mx, my, md = (np.bincount(labels, w * v, n) / sw for v in (x, y, d))
    coef = np.full((n, 3), np.nan)
    if fit == "constant":
        coef[:, 0], coef[:, 1], coef[:, 2] = 0.0, 0.0, md
        return coef
    ok = sw > 0
    xc, yc, dc = x - mx[labels], y - my[labels], d - md[labels]
    sxx, sxy, syy = (np.bincount(labels, w * p, n) for p in (xc * xc, xc * yc, yc * yc))
    sxd, syd = (np.bincount(labels, w * p, n) for p in (xc * dc, yc * dc))
    # a tiny ridge keeps a region measured along one line solvable (its slope across that line goes to 0)
    ridge = 1e-6 * (sxx + syy) + 1e-9
    a11, a12, a22 = sxx + ridge, sxy, syy + ridge
    det = a11 * a22 - a12 * a12
    with np.errstate(invalid="ignore", divide="ignore"):
        a = (sxd * a22 - syd * a12) / det
        b = (syd * a11 - sxd * a12) / det
    coef[ok, 0], coef[ok, 1] = a[ok], b[ok]
    coef[ok, 2] = md[ok] - a[ok] * mx[ok] - b[ok] * my[ok]
    return coef


def segment_planes(wide: np.ndarray, d: np.ndarray, c: np.ndarray, rig: TeleWideRig,
                   config: SegmentConfig) -> np.ndarray:
    """(H, W) float32: each measured region's plane over its pixels outside the tele FOV that have no
    measurement, NaN everywhere else.

    Args:
        wide: (H, W, 3) uint8 RGB; d: (H, W) measured disparity (NaN = none), wide px; c: its confidence.
    """
    labels = segment_image(wide, config)
    n = int(labels.max()) + 1
    measured = np.isfinite(d) & (c > 0) & (d > 0)
    size = np.bincount(labels.ravel(), minlength=n)
    ys, xs = np.nonzero(measured)
    lab = labels[ys, xs]
    values = d[ys, xs].astype(np.float64)
    count = np.bincount(lab, minlength=n)
    used = (count >= config.min_pixels) & (count >= config.min_fraction * size)
    out = np.full(d.shape, np.nan, np.float32)
    if not used.any():
        return out
    x, y = xs.astype(np.float64), ys.astype(np.float64)
    w = np.ones_like(values)
    for _ in range(3):
        coef = _weighted_planes(lab, x, y, values, w, n, config.fit)
        r = np.abs(values - (coef[lab, 0] * x + coef[lab, 1] * y + coef[lab, 2]))
        scale = np.maximum(config.huber_px, 0.05 * values)
        w = np.where(r <= scale, 1.0, scale / np.maximum(r, 1e-12))
    lo = np.full(n, np.inf)
    hi = np.zeros(n)
    np.minimum.at(lo, lab, values)
    np.maximum.at(hi, lab, values)
    target = ~measured & ~rig.tele_mask() & used[labels]
    ty, tx = np.nonzero(target)
    tl = labels[ty, tx]
    v = coef[tl, 0] * tx + coef[tl, 1] * ty + coef[tl, 2]
    out[ty, tx] = np.clip(v, lo[tl] / config.clip, hi[tl] * config.clip)
    return out
