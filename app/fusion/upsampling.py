"""Edge-aware upsampling of a working-grid disparity map to the input image's size.

A pair larger than the working budget is matched, completed and fused on a smaller grid
(:mod:`app.geometry.working_size`). Its disparity comes back to the input size here: resampled, multiplied
by the size ratio (a disparity is a length along x), and its depth edges moved onto the edges of the
full-size wide image, which a plain bilinear resize would blur over a few input pixels and place where
the coarse grid had them.

Methods (:data:`UPSAMPLERS`; docs/working-resolution.md measures them, accuracy and time):

* ``bilinear``: the validity-weighted bilinear resize alone (:func:`app.geometry.resample.resize_map`).
* ``jbu``: joint bilateral upsampling on the 2x2 working pixels around each input pixel, weighted by their
  bilinear weight and by how close the input pixel's grey level is to theirs. Only the cells that hold a
  depth edge are computed this way; everywhere else it is the bilinear resize. Every value it gives lies
  between measured neighbours of one side of an edge, not on a ramp across it.
* ``fast_guided``: the guided filter's linear coefficients computed on the working grid (guided by the
  downsized wide image), resized, and applied to the full-size grey image (He and Sun 2015).
* ``guided``, ``joint_bilateral``, ``fgs``: OpenCV's ximgproc guided filter, joint bilateral filter and Fast
  Global Smoother, run at the full size on the bilinear map, guided by the full-size wide image.

Maps are float32 (h, w) / (H, W) with NaN for "no value"; an input pixel is NaN where less than half of its
bilinear support on the working grid has a value. Images are (H, W, 3) uint8 RGB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from app.errors import InvalidInput
from app.geometry.resample import fill_invalid_nearest, resize_map

UPSAMPLERS = ("bilinear", "jbu", "fast_guided", "guided", "joint_bilateral", "fgs")


@dataclass(frozen=True)
class UpsampleConfig:
    """How :func:`upsample_disparity` brings a working-grid map to the input size.

    Attributes:
        method: one of :data:`UPSAMPLERS`.
        sigma_grey: ``jbu``: the grey-level difference (0-255) at which a neighbour's weight falls to
            exp(-1/2); ``joint_bilateral``: its sigmaColor.
        edge_px: ``jbu``: a working cell is a depth edge when its 2x2 disparities differ by more than this
            (working px); only those cells are computed jointly.
        radius_px: ``fast_guided``, ``guided``: the filter radius in working pixels (times the size ratio
            at the full size).
        jbf_radius_px: ``joint_bilateral``: its radius in working pixels (its cost grows with the square of
            the radius at the full size: 24 s for 2 working px at 12 MP).
        eps: ``fast_guided``, ``guided``: the regularisation, as a grey-level variance (0-255 squared).
        fgs_lambda, fgs_sigma: ``fgs``: the smoothness weight and the guide's colour range (0-255).
    """

    method: str = "jbu"
    sigma_grey: float = 8.0
    edge_px: float = 1.0
    radius_px: int = 2
    jbf_radius_px: int = 1
    eps: float = 50.0
    fgs_lambda: float = 20.0
    fgs_sigma: float = 8.0

    def __post_init__(self) -> None:
        if self.method not in UPSAMPLERS:
            raise InvalidInput(f"upsampling method must be one of {', '.join(UPSAMPLERS)}, got {self.method!r}")
        if not (self.sigma_grey > 0 and self.edge_px >= 0 and self.radius_px >= 1 and self.jbf_radius_px >= 1
                and self.eps > 0
                and self.fgs_lambda > 0 and self.fgs_sigma > 0):
            raise InvalidInput(f"invalid upsampling config {self}")


def grey(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 luma of an (H, W, 3) uint8 RGB image."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def upsample_disparity(disparity: np.ndarray, wide: np.ndarray,
                       config: UpsampleConfig = UpsampleConfig()) -> np.ndarray:
    """A working-grid disparity at the full size of ``wide``, in the full size's pixels.

    Args:
        disparity: (h, w) float32, working px, NaN = no value; h <= H and w <= W.
        wide: (H, W, 3) uint8 RGB, the full-size wide image (the guide).
    Returns:
        (H, W) float32 disparity in input wide px (the working values times W / w), NaN where the working
        map has no value.
    """
    d = np.asarray(disparity, np.float32)
    H, W = wide.shape[:2]
    h, w = d.shape
    if h > H or w > W or wide.ndim != 3:
        raise InvalidInput(f"cannot upsample a {w}x{h} map to a {wide.shape[1::-1]} image")
    ratio = np.float32(W / w)
    base = resize_map(d, (H, W))
    holes = not np.isfinite(d).all()
    if config.method == "bilinear" or not np.isfinite(d).any():
        base *= ratio
        return base
    # full-size passes cost most at 12 MP: the common answer without holes skips the masking ones
    valid = np.isfinite(base) if holes else None
    dense = fill_invalid_nearest(d) if holes else d
    if config.method == "jbu":
        out = _jbu(dense, np.where(valid, base, 0).astype(np.float32) if holes else base, grey(wide), config)
    elif config.method == "fast_guided":
        out = _fast_guided(dense, grey(wide), config)
    else:
        out = _full_size_filter(dense, wide, config)
    out *= ratio
    if holes:
        out[~valid] = np.nan
    return out


def upsample_confidence(confidence: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """A working-grid confidence in [0, 1] resized (bilinear) to ``hw``."""
    c = np.asarray(confidence, np.float32)
    if c.shape == tuple(hw):
        return c.copy()
    return np.clip(cv2.resize(c, (int(hw[1]), int(hw[0])), interpolation=cv2.INTER_LINEAR), 0, 1)


# -- joint bilateral upsampling on the edge cells ---------------------------------------------------------
def _source_coords(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray]:
    """For each output index along one axis, the lower of its two bilinear source indices (clipped so that
    it and the next one lie inside ``n_in``) and the weight of the upper one, as cv2.resize's bilinear
    uses them (pixel centres aligned)."""
    u = (np.arange(n_out, dtype=np.float64) + 0.5) * (n_in / n_out) - 0.5
    u = np.clip(u, 0, n_in - 1)
    i0 = np.minimum(np.floor(u).astype(np.intp), max(n_in - 2, 0))
    return i0, (u - i0).astype(np.float32)


def _jbu(dense: np.ndarray, out: np.ndarray, guide: np.ndarray, config: UpsampleConfig) -> np.ndarray:
    """``out`` (the bilinear map, finite, float32) with the pixels of edge cells replaced, in place, by a 2x2
    joint bilateral mean."""
    h, w = dense.shape
    H, W = guide.shape
    if h < 2 or w < 2:
        return out
    # the working grid's grey levels, as the area average of the input pixels each working pixel covers
    guide_w = cv2.resize(guide, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
    # a cell (i, j) spans working pixels i..i+1, j..j+1; it is an edge cell when their values differ
    quad = np.stack([dense[:-1, :-1], dense[:-1, 1:], dense[1:, :-1], dense[1:, 1:]])
    edge = (quad.max(axis=0) - quad.min(axis=0)) > config.edge_px
    if not edge.any():
        return out
    y0, fy = _source_coords(H, h)
    x0, fx = _source_coords(W, w)
    # the input pixels whose bilinear cell is an edge cell
    ys, xs = np.nonzero(edge[y0][:, x0])
    if ys.size == 0:
        return out
    i, j = y0[ys], x0[xs]
    wy, wx = fy[ys], fx[xs]
    g = guide[ys, xs].astype(np.float32)
    inv = np.float32(-0.5 / config.sigma_grey ** 2)
    num = np.zeros(ys.size, np.float32)
    den = np.zeros(ys.size, np.float32)
    corners = ((0, 0, (1 - wy) * (1 - wx)), (0, 1, (1 - wy) * wx), (1, 0, wy * (1 - wx)), (1, 1, wy * wx))
    for di, dj, wgt in corners:
        diff = guide_w[i + di, j + dj] - g
        k = (wgt + np.float32(1e-3)) * np.exp(diff * diff * inv)
        num += k * dense[i + di, j + dj]
        den += k
    out[ys, xs] = num / den
    return out


# -- guided filters -------------------------------------------------------------------------------------
def _box(a: np.ndarray, r: int) -> np.ndarray:
    return cv2.boxFilter(a, -1, (2 * r + 1, 2 * r + 1), borderType=cv2.BORDER_REFLECT)


def _fast_guided(dense: np.ndarray, guide: np.ndarray, config: UpsampleConfig) -> np.ndarray:
    """The guided filter's coefficients on the working grid, applied to the full-size grey image."""
    h, w = dense.shape
    H, W = guide.shape
    I_w = cv2.resize(guide, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
    r = config.radius_px
    mean_i, mean_p = _box(I_w, r), _box(dense, r)
    cov = _box(I_w * dense, r) - mean_i * mean_p
    var = _box(I_w * I_w, r) - mean_i * mean_i
    a = cov / (var + np.float32(config.eps))
    b = mean_p - a * mean_i
    A = cv2.resize(_box(a, r), (W, H), interpolation=cv2.INTER_LINEAR)
    B = cv2.resize(_box(b, r), (W, H), interpolation=cv2.INTER_LINEAR)
    return cv2.add(cv2.multiply(A, guide.astype(np.float32)), B)


def _full_size_filter(dense: np.ndarray, wide: np.ndarray, config: UpsampleConfig) -> np.ndarray:
    H, W = wide.shape[:2]
    up = cv2.resize(dense, (W, H), interpolation=cv2.INTER_LINEAR)
    ratio = W / dense.shape[1]
    if config.method == "guided":
        return cv2.ximgproc.guidedFilter(grey(wide), up, max(1, math.ceil(config.radius_px * ratio)), config.eps)
    if config.method == "joint_bilateral":
        r = max(1, math.ceil(config.jbf_radius_px * ratio))
        return cv2.ximgproc.jointBilateralFilter(wide.astype(np.float32), up, 2 * r + 1, config.sigma_grey, r)
    return cv2.ximgproc.fastGlobalSmootherFilter(wide, up, config.fgs_lambda, config.fgs_sigma)
