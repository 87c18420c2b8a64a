"""Classical completion of a centre (tele-FOV) disparity estimate to the full wide FOV.

A stereo estimate exists only inside the tele FOV (and has holes there). These functions fill every pixel
that has no centre estimate from the wide image and the centre estimate alone -- no trained model:

* :func:`row_fill` -- the baseline: the nearest valid centre value in the same row.
* :func:`background_planes` -- robust planes fitted per horizontal band to the farthest ``quantile`` of the
  centre disparities (the background) and extended outward, with a separate ground plane for the rows
  below the tele FOV (a street's road, a room's floor); the surround far from the centre is mostly
  background. The defaults were chosen on the real train split (KITTI 2012 streets and Middlebury rooms,
  ``python -m app tune real``, docs/tuning.md); on it the best ``quantile`` is 1.0, the band's dominant
  plane.
* :func:`geodesic_fill` -- the nearest centre value along image paths that are expensive across colour
  edges, so objects cut by the tele border continue outward until their edge; beyond a geodesic distance
  cut-off the background planes are used.
* :func:`fgs_fill` -- confidence-weighted Fast Global Smoother propagation (``FGS(d*c) / FGS(c)``).
* :func:`complete_surround` -- one of the above, chosen by a frozen :class:`CompletionConfig`.

All maps are float32 (H, W) disparities in wide pixels with NaN for "no estimate"; confidences are float32
(H, W) in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
import scipy.sparse as sp
from numpy.lib.stride_tricks import sliding_window_view
from scipy.sparse.csgraph import dijkstra

from app.dataclass_io import config_from_dict
from app.errors import InvalidInput
from app.fusion.seam import fgs_normalised
from app.geometry import TeleWideRig
from app.geometry.resample import resize_map

METHODS = ("row", "planes", "geodesic", "fgs")
CENTRE_HOLES = ("row", "background", "method")


@dataclass(frozen=True)
class StreetConfig:
    """Street sides: what lies left and right of the tele FOV in a street scene.

    A camera looking down a street sees the road and, beside it, facades, parked cars and fences that run
    along the road, parallel to the optical axis. Such a surface has disparity zero at the vanishing point
    (the tele FOV's centre: the two cameras' parallel axes) and its disparity grows linearly with the
    distance from it, so a row whose FOV edge at column ``x_e`` shows disparity ``e`` continues outward as
    ``e * (x - cx) / (x_e - cx)``. The road itself keeps its disparity along a row. A row continues as road
    when its edge value is not in front of the ground plane there (within ``road_tol_px``); otherwise
    (an object, or a row above the horizon) it continues as a side surface. A band plane fitted to the
    centre does neither: on the real train split's KITTI frames the planes were wrong on about 80 % of the
    pixels beside the FOV.

    The scene counts as a street when the centre shows a ground plane (:func:`ground_plane`) whose horizon
    (its zero-disparity row at ``cx``) lies between ``horizon[0]`` and ``horizon[1]`` of the image height.
    A room or a close-up has no such horizon (Middlebury: far above the image, or no ground at all), and
    nothing changes for it.

    Attributes:
        enabled: whether street sides are used at all.
        edge_matches: the row's matches nearest the FOV's edge whose median gives ``e`` (and ``x_e``); the
            right edge includes SGBM's band right of the FOV.
        road_tol_px: how far in front of the ground plane an edge value may lie and still be road.
        horizon: the range of the horizon row, as fractions of the image height, for a street.
        down_to_ground: below the FOV, continue what stands in its last rows (a car, a wall) straight down
            until the ground plane comes nearer than it (an upright surface's disparity does not change
            with the row); else the rows below take the ground plane alone.
        hidden_strip: continue the left side into the FOV too, over each row's pixels left of its first
            match (:func:`street_strip`). The tele image does not see them: a wide pixel at x with
            disparity d is seen at x - d, left of the tele's edge. They are the same street side as the
            columns left of the FOV, so the same continuation holds; the row's neighbour holds it
            constant instead.
        smooth_rows: each row's continuation (its value at the FOV's edge and its slope) is the running
            median over this fraction of the FOV's rows centred on it; 0 takes each row alone.
    """

    enabled: bool = True
    edge_matches: int = 8
    road_tol_px: float = 3.0
    horizon: tuple[float, float] = (0.3, 0.7)
    down_to_ground: bool = True
    hidden_strip: bool = True
    smooth_rows: float = 0.2

    def __post_init__(self) -> None:
        if not (self.edge_matches >= 1 and self.road_tol_px >= 0 and len(self.horizon) == 2
                and 0 <= self.smooth_rows <= 1
                and 0 <= self.horizon[0] <= self.horizon[1] <= 1):
            raise InvalidInput(f"invalid street config {self}")


@dataclass(frozen=True)
class PlaneConfig:
    """Background planes.

    Attributes:
        n_bands: horizontal bands the tele FOV's rows are split into; one plane per band.
        quantile: the fraction of each band's centre pixels with the smallest disparity taken as background
            (1.0: all of them, the band's dominant plane wins the RANSAC).
        vertical: 'plane' extends the top/bottom band's plane above/below the tele FOV with its fitted
            vertical slope; 'constant' holds the value of the FOV's top/bottom row.
        inlier_px: RANSAC inlier threshold and IRLS (Huber) scale, wide pixels.
        ransac_iters: RANSAC hypotheses per band (from a fixed seed: the fit is deterministic).
        behind_penalty: RANSAC score penalty per point behind a hypothesis (see :func:`fit_plane_robust`).
        min_points: bands with fewer background points borrow the nearest good band's plane.
        max_points: background points per band are subsampled to this many for speed.
        ground_rows: the fraction of the tele FOV's rows, counted from its bottom, that a separate ground
            plane is fitted to (all their valid pixels, not a background quantile); the rows below the FOV
            then take that plane instead of the bottom band's. A street's road and a room's floor fill the
            bottom of the picture, and their disparity grows linearly toward the bottom edge; a band's
            plane fitted to the background above them does not. 0 turns it off.
        ground_slope_x: whether the ground plane keeps its fitted horizontal slope; False fits d = b y + c
            (a level ground seen by a level rectified rig has no horizontal slope).
        street: the sides of the tele FOV's rows in a street scene (:class:`StreetConfig`).
    """

    n_bands: int = 8
    quantile: float = 1.0
    vertical: str = "constant"
    inlier_px: float = 2.5
    ransac_iters: int = 64
    behind_penalty: float = 1.0
    min_points: int = 30
    max_points: int = 1000
    ground_rows: float = 0.25
    ground_slope_x: bool = True
    street: StreetConfig = field(default_factory=StreetConfig)

    def __post_init__(self) -> None:
        if not (self.n_bands >= 1 and 0 < self.quantile <= 1 and self.inlier_px > 0 and self.min_points >= 3
                and 0 <= self.ground_rows <= 1):
            raise InvalidInput(f"invalid plane config {self}")
        if self.vertical not in ("plane", "constant"):
            raise InvalidInput(f"vertical must be 'plane' or 'constant', got {self.vertical!r}")


@dataclass(frozen=True)
class GeodesicConfig:
    """Geodesic nearest-value fill.

    Attributes:
        sigma_color: colour difference (RGB, 0-255) that doubles the cost of a step; smaller stops the
            fill at weaker edges.
        cutoff_px: geodesic distance (in wide pixels of flat colour) beyond which the planes are used.
        scale: working scale of the graph search (0.5 = half resolution), for speed.
        blur_px: Gaussian sigma (wide px) applied to the guide so texture noise does not read as edges.
    """

    sigma_color: float = 5.0
    cutoff_px: float = 12.0
    scale: float = 0.5
    blur_px: float = 1.0

    def __post_init__(self) -> None:
        if not (self.sigma_color > 0 and self.cutoff_px >= 0 and 0 < self.scale <= 1 and self.blur_px >= 0):
            raise InvalidInput(f"invalid geodesic config {self}")


@dataclass(frozen=True)
class FgsFillConfig:
    """Confidence-weighted FGS propagation.

    Attributes:
        lam, sigma_color: FGS smoothness weight and guide colour range (0-255).
        min_support: pixels whose filtered confidence is below this take the fallback (the planes).
    """

    lam: float = 100.0
    sigma_color: float = 2.0
    min_support: float = 0.02

    def __post_init__(self) -> None:
        if not (self.lam > 0 and self.sigma_color > 0 and self.min_support >= 0):
            raise InvalidInput(f"invalid FGS fill config {self}")


@dataclass(frozen=True)
class CompletionConfig:
    """How :func:`complete_surround` fills the pixels without a centre estimate.

    Attributes:
        method: 'row' (:func:`row_fill`), 'planes' (:func:`background_planes` alone), 'geodesic' (geodesic
            fill with the planes beyond the cut-off: the ``prop`` fusion mode) or 'fgs' (:func:`fgs_fill`
            with the planes where FGS has no support).
        decay_px: the confidence of a filled pixel is its source's times exp(-distance / decay_px).
        plane_confidence: the confidence given to pixels filled from the background planes.
        centre_holes: 'row' closes the holes inside the tele FOV with the nearest valid value in their row
            (:func:`fill_centre_holes`) before the method fills the rest; 'background' with the farther of
            the row's two neighbours, where it has both; 'method' leaves them to the method.
    """

    method: str = "geodesic"
    planes: PlaneConfig = field(default_factory=PlaneConfig)
    geodesic: GeodesicConfig = field(default_factory=GeodesicConfig)
    fgs: FgsFillConfig = field(default_factory=FgsFillConfig)
    decay_px: float = 50.0
    plane_confidence: float = 0.1
    centre_holes: str = "background"

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InvalidInput(f"method must be one of {METHODS}, got {self.method!r}")
        if self.centre_holes not in CENTRE_HOLES:
            raise InvalidInput(f"centre_holes must be one of {CENTRE_HOLES}, got {self.centre_holes!r}")
        if not (self.decay_px > 0 and 0 <= self.plane_confidence <= 1):
            raise InvalidInput(f"invalid completion config {self}")


# StreetConfig fields added after street sides first shipped (RGBD-SHG-SIDENet and SHG-Fusion 0.6.0), with
# the value that turns each off
STREET_ADDED = {"hidden_strip": False, "smooth_rows": 0.0}


def completion_from_record(record: dict) -> CompletionConfig:
    """The completion settings a model manifest or a training cache recorded.

    Records written before :class:`StreetConfig` existed hold no ``planes.street``; they were made without
    street sides, so those are off for them (the default would turn them on and feed such a model a prior
    it never saw). Likewise a street field added later (``STREET_ADDED``) reads, where a record lacks it,
    as the value that reproduces the street sides the record was made with."""
    planes = record.get("planes", {})
    street = {**STREET_ADDED, **planes.get("street", {"enabled": False})}
    record = {**record, "planes": {**planes, "street": street}}
    return config_from_dict(CompletionConfig, record)


# -- input checks --------------------------------------------------------------------------------------

def _check_centre(centre: np.ndarray, confidence: np.ndarray | None,
                  rig: TeleWideRig) -> tuple[np.ndarray, np.ndarray]:
    """The centre map as float32 and its confidence (1 where finite if not given), both (H, W)."""
    d = np.asarray(centre, np.float32)
    if d.shape != tuple(rig.wide_hw):
        raise InvalidInput(f"centre map is {d.shape}, the rig's wide image is {tuple(rig.wide_hw)}")
    if confidence is None:
        c = np.isfinite(d).astype(np.float32)
    else:
        c = np.asarray(confidence, np.float32)
        if c.shape != d.shape:
            raise InvalidInput(f"confidence is {c.shape}, the centre map is {d.shape}")
    return d, np.where(np.isfinite(d), np.clip(c, 0, 1), 0).astype(np.float32)


def _check_wide(wide: np.ndarray, rig: TeleWideRig) -> None:
    if wide.dtype != np.uint8 or wide.shape != tuple(rig.wide_hw) + (3,):
        raise InvalidInput(f"wide image must be uint8 {tuple(rig.wide_hw)}x3, got {wide.dtype} {wide.shape}")


def _keep_centre(d: np.ndarray, c: np.ndarray, filled: np.ndarray,
                 filled_conf: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Valid centre pixels keep their value and confidence, the others take ``filled``; the confidence is 0
    wherever the result is still NaN."""
    valid = np.isfinite(d)
    out = np.where(valid, d, filled).astype(np.float32)
    conf = np.where(valid, c, np.where(np.isfinite(out), filled_conf, 0))
    return out, conf.astype(np.float32)


def _apply_fallback(val: np.ndarray, conf: np.ndarray, fallback: np.ndarray | None,
                    fallback_confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Where ``val`` is NaN, take ``fallback`` (if given) with ``fallback_confidence``."""
    if fallback is None:
        return val, conf
    use = ~np.isfinite(val) & np.isfinite(fallback)
    return np.where(use, fallback, val), np.where(use, fallback_confidence, conf)


# -- row fill (the baseline) ---------------------------------------------------------------------------

def _row_neighbours(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Columns of the nearest valid pixel left and right of each pixel in its row (-1 where there is none)
    and their distances (inf where there is none)."""
    h, w = valid.shape
    cols = np.broadcast_to(np.arange(w), (h, w))
    left = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)
    right = np.minimum.accumulate(np.where(valid, cols, w)[:, ::-1], axis=1)[:, ::-1]
    dist_l = np.where(left >= 0, cols - left, np.inf)
    dist_r = np.where(right < w, right - cols, np.inf)
    return left, np.where(right < w, right, -1), dist_l, dist_r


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


def fill_centre_holes(centre: np.ndarray, confidence: np.ndarray, rig: TeleWideRig,
                      decay_px: float = 50.0, background: bool = False,
                      strip: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Close the holes of a centre estimate inside the tele FOV with a valid value of their row.

    Most of SGBM's holes are occlusions beside a near object and the strip along the FOV's left edge whose
    match leaves the tele image; both are continued better by their row's neighbour than by the geodesic
    fill or the planes (real train split: KITTI D1-cen 6.15 against 6.89 %), and in a street the strip
    better still by the street side (``strip``: 5.94 against 6.12 %).
    ``background`` takes the farther of the two neighbours instead of the nearer one where a hole has
    both: an occluded pixel belongs to the surface behind the object that hides it. ``strip`` (from
    :func:`street_strip`), where finite, replaces the row's neighbour over the strip left of the row's
    first match. Rows of the FOV with no valid value are left NaN for the completion method.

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
        # the holes with no valid pixel left of them in their row
        hidden = ~np.logical_or.accumulate(np.isfinite(d), axis=1) & np.isfinite(continued)
        filled = np.where(hidden, continued, filled)
    out_d[y0:y1, x0:x1] = filled
    out_c[y0:y1, x0:x1] = filled_c
    return out_d, out_c


# -- background planes ---------------------------------------------------------------------------------

def _plane_design(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.stack([x, y, np.ones_like(x)], axis=-1)


def fit_plane_robust(x: np.ndarray, y: np.ndarray, d: np.ndarray, inlier_px: float, iters: int,
                     behind_penalty: float = 0.0, seed: int = 0, slope_x: bool = True) -> np.ndarray | None:
    """Robust plane d = a x + b y + c: RANSAC (deterministic, ``seed``) then Huber IRLS on the inliers.

    Hypotheses are scored by MSAC (squared residuals truncated at ``inlier_px``); a point behind a
    hypothesis (smaller disparity by more than ``inlier_px``) costs ``1 + behind_penalty`` times the
    truncation: a background surface has nothing behind it, so a nearer object that covers most of the
    points does not win over the true background. ``slope_x=False`` fits d = b y + c (a = 0).
    Coordinates are centred internally for conditioning. Returns (a, b, c) in the caller's coordinates, or
    None when fewer points than unknowns are given.
    """
    n = len(d)
    k = 3 if slope_x else 2
    if n < k:
        return None
    mx, my = float(x.mean()), float(y.mean())
    A = _plane_design(x - mx, y - my) if slope_x else np.stack([y - my, np.ones_like(y)], axis=-1)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n, size=(iters, k))
    systems = A[picks]  # (iters, k, k)
    ok = np.abs(np.linalg.det(systems)) > 1e-6
    if ok.any():
        hyps = np.linalg.solve(systems[ok], d[picks[ok]][..., None])[..., 0]  # (m, k)
        resid = d[:, None] - A @ hyps.T  # (n, m), > 0: the point is in front of the plane
        # MSAC: truncated squared residuals, so among planes with similar inlier counts the one that fits
        # its inliers best wins (a slanted plane grazing a narrow strip loses to the flat one)
        t2 = inlier_px ** 2
        cost = np.minimum(resid ** 2, t2) + behind_penalty * t2 * (resid <= -inlier_px)
        best = np.abs(resid[:, int(np.argmin(cost.sum(axis=0)))]) < inlier_px
    else:  # collinear samples only (e.g. a single row): fall back to all points
        best = np.ones(n, bool)
    if best.sum() < k:
        best = np.ones(n, bool)
    Ab, db = A[best], d[best]
    w = np.ones(len(db))
    for _ in range(5):
        sw = np.sqrt(w)[:, None]
        p, *_ = np.linalg.lstsq(Ab * sw, db * sw[:, 0], rcond=None)
        r = np.abs(Ab @ p - db)
        w = np.minimum(1.0, inlier_px / np.maximum(r, 1e-9))  # Huber weights
    a, b, c0 = p if slope_x else (0.0, *p)
    return np.array([a, b, c0 - a * mx - b * my])


def _band_planes(d: np.ndarray, valid: np.ndarray, rig: TeleWideRig,
                 config: PlaneConfig) -> tuple[np.ndarray, np.ndarray]:
    """One plane per band of the tele FOV's rows; returns (planes (n, 3) with NaN rows for failed bands,
    band centre rows (n,))."""
    _, y0, _, y1 = rig.tele_rect
    edges = np.linspace(y0, y1, config.n_bands + 1).round().astype(int)
    planes = np.full((config.n_bands, 3), np.nan)
    for k in range(config.n_bands):
        ys, xs = np.nonzero(valid[edges[k]:edges[k + 1]])
        vals = d[edges[k]:edges[k + 1]][ys, xs]
        if len(vals) < config.min_points:
            continue
        # by rank, not by a threshold value: ties (e.g. a fronto-parallel object) must not pull in more
        n_keep = max(3, round(config.quantile * len(vals)))
        if n_keep < len(vals):  # sorted back to raster order so the subsample below stays spread out
            keep = np.sort(np.argpartition(vals, n_keep - 1)[:n_keep])
            ys, xs, vals = ys[keep], xs[keep], vals[keep]
        ys = ys + edges[k]
        sel = _spread_subsample(len(vals), config.max_points)  # deterministic and spread over the band
        ys, xs, vals = ys[sel], xs[sel], vals[sel]
        if len(vals) >= config.min_points:
            p = fit_plane_robust(xs.astype(float), ys.astype(float), vals.astype(float),
                                 config.inlier_px, config.ransac_iters, config.behind_penalty, seed=k)
            if p is not None:
                planes[k] = p
    return planes, (edges[:-1] + edges[1:] - 1) / 2.0


def _spread_subsample(n: int, k: int) -> np.ndarray:
    """``k`` indices spread evenly over ``range(n)`` (all of them when ``n <= k``): deterministic."""
    return np.arange(n) if n <= k else np.linspace(0, n - 1, k).astype(int)


def ground_plane(d: np.ndarray, valid: np.ndarray, rig: TeleWideRig, config: PlaneConfig) -> np.ndarray | None:
    """The robust plane (a, b, c) of the bottom ``config.ground_rows`` of the tele FOV's valid pixels, or
    None when it is off, has too few points, or is not a ground: its disparity must grow toward the
    bottom of the image (b > 0), else a wall or an object fills the bottom rows and the band planes are
    the better guess."""
    if config.ground_rows <= 0:
        return None
    _, y0, _, y1 = rig.tele_rect
    top = int(round(y1 - config.ground_rows * (y1 - y0)))
    ys, xs = np.nonzero(valid[top:y1])
    if len(ys) < config.min_points:
        return None
    vals = d[top:y1][ys, xs]
    sel = _spread_subsample(len(vals), config.max_points)
    ys, xs, vals = (ys[sel] + top).astype(float), xs[sel].astype(float), vals[sel].astype(float)
    p = fit_plane_robust(xs, ys, vals, config.inlier_px, config.ransac_iters, seed=1000,
                         slope_x=config.ground_slope_x)
    if p is None or p[1] <= 0:
        return None
    return p


def _fill_failed_bands(planes: np.ndarray) -> np.ndarray:
    """Bands without a plane borrow the nearest band's plane."""
    good = np.flatnonzero(np.isfinite(planes[:, 0]))
    nearest = good[np.abs(np.arange(len(planes))[:, None] - good[None, :]).argmin(axis=1)]
    return planes[nearest]


def background_planes(centre: np.ndarray, rig: TeleWideRig, confidence: np.ndarray | None = None,
                      config: PlaneConfig = PlaneConfig()) -> np.ndarray:
    """A dense background disparity map from robust planes fitted per horizontal band.

    In each of ``config.n_bands`` bands of the tele FOV's rows, the ``quantile`` of valid centre pixels
    with the smallest disparity (the farthest: background) is fitted with a plane. Each row's value is the
    linear blend of the two nearest bands' planes (by band centre), so the map has no steps between bands;
    rows above/below the FOV use the top/bottom plane (see ``config.vertical``), and the rows below it the
    ground plane when ``config.ground_rows`` asks for one and the centre shows one (:func:`ground_plane`).
    Values are clipped at 0.

    Args:
        centre: (H, W) disparity, wide px, NaN = no estimate; (H, W) = rig.wide_hw.
        confidence: optional (H, W); pixels with confidence 0 are not used.
    Returns:
        float32 (H, W) plane disparities everywhere (also inside the tele FOV); all NaN if no band had
        enough points.
    """
    d, c = _check_centre(centre, confidence, rig)
    return _background_planes(d, c, rig, config, _street(d, c, rig, config))


def _street(d: np.ndarray, c: np.ndarray, rig: TeleWideRig,
            config: PlaneConfig) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The ground plane of the tele FOV's bottom rows (:func:`ground_plane`, or None) and, when street sides
    are on and the scene is a street (:func:`is_street`), the street sides (:func:`street_sides`; else
    None). Computed once per completion: the planes and the FOV's hidden strip both use them."""
    ground = ground_plane(d, np.isfinite(d) & (c > 0) & rig.tele_mask(), rig, config)
    if ground is None or not (config.street.enabled and is_street(ground, rig, config.street)):
        return ground, None
    # the edge values may come from SGBM's band too: they are read per row, not fitted
    return ground, street_sides(d, np.isfinite(d) & (c > 0), ground, rig, config.street)


def _hidden_strip(sides: np.ndarray | None, rig: TeleWideRig, config: StreetConfig) -> np.ndarray | None:
    """The street sides inside the tele FOV (the strip left of each row's first match), or None."""
    if sides is None or not config.hidden_strip:
        return None
    return np.where(rig.tele_mask(), sides, np.nan).astype(np.float32)


def _background_planes(d: np.ndarray, c: np.ndarray, rig: TeleWideRig, config: PlaneConfig,
                       street: tuple[np.ndarray | None, np.ndarray | None]) -> np.ndarray:
    """:func:`background_planes` of a checked centre, with its :func:`_street` already computed."""
    # fitted to the tele FOV's pixels only: SGBM's matches right of it (classical_stereo's band) exist only
    # where something is near enough for the tele to see it, a sample biased toward the foreground
    valid = np.isfinite(d) & (c > 0) & rig.tele_mask()
    h, w = d.shape
    planes, centres = _band_planes(d, valid, rig, config)
    if not np.isfinite(planes[:, 0]).any():
        return np.full((h, w), np.nan, np.float32)
    planes = _fill_failed_bands(planes)
    _, y0, _, y1 = rig.tele_rect
    rows = np.arange(h, dtype=float)
    eval_rows = np.clip(rows, y0, y1 - 1) if config.vertical == "constant" else rows
    # blend weights of each row between consecutive band centres (constant beyond the first/last centre)
    t = np.interp(rows, centres, np.arange(len(centres), dtype=float))
    lo = np.floor(t).astype(int)
    hi = np.minimum(lo + 1, len(centres) - 1)
    frac = (t - lo)[:, None]
    xs = np.arange(w, dtype=float)[None, :]
    yy = eval_rows[:, None]

    def plane_at(k: np.ndarray) -> np.ndarray:
        p = planes[k]
        return p[:, 0:1] * xs + p[:, 1:2] * yy + p[:, 2:3]

    out = (1 - frac) * plane_at(lo) + frac * plane_at(hi)
    ground, sides = street
    if ground is not None:
        below = slice(y1, h)
        out[below] = ground[0] * xs + ground[1] * rows[below, None] + ground[2]
        if sides is not None:
            out = np.where(np.isfinite(sides) & ~rig.tele_mask(), sides, out)
            if config.street.down_to_ground:
                measured = np.isfinite(d) & (c > 0)
                out[below] = np.fmax(out[below], _bottom_profile(d, measured, sides, rig, config.street)[None, :])
    return np.maximum(out, 0).astype(np.float32)


def street_scene(centre: np.ndarray, confidence: np.ndarray | None, rig: TeleWideRig,
                 config: PlaneConfig = PlaneConfig()) -> bool:
    """Whether a centre estimate shows a street: the tele FOV's bottom rows hold a ground plane
    (:func:`ground_plane`) whose horizon lies where :class:`StreetConfig` expects a street's
    (:func:`is_street`). Rooms and close-ups do not pass: on the real split no Middlebury room does, and 113
    of the 124 KITTI train frames (28 of the 31 val frames) do."""
    d, c = _check_centre(centre, confidence, rig)
    ground = ground_plane(d, np.isfinite(d) & (c > 0) & rig.tele_mask(), rig, config)
    return ground is not None and is_street(ground, rig, config.street)


def street_strip(centre: np.ndarray, confidence: np.ndarray | None, rig: TeleWideRig,
                 config: PlaneConfig = PlaneConfig()) -> np.ndarray | None:
    """The street sides' values (:func:`street_sides`) over each tele FOV row's pixels left of its first
    match, the strip the tele image does not see (``StreetConfig.hidden_strip``); NaN elsewhere. None when
    street sides or the strip are off or the scene is no street."""
    if not (config.street.enabled and config.street.hidden_strip):
        return None
    d, c = _check_centre(centre, confidence, rig)
    return _hidden_strip(_street(d, c, rig, config)[1], rig, config.street)


def _vanishing_column(rig: TeleWideRig) -> float:
    x0, _, x1, _ = rig.tele_rect
    return (x0 + x1 - 1) / 2.0


def is_street(ground: np.ndarray, rig: TeleWideRig, config: StreetConfig) -> bool:
    """Whether a ground plane (a, b, c) has its horizon, the row where it reaches zero disparity at the
    vanishing column, inside ``config.horizon`` of the image height: a camera looking along a ground
    that reaches far away."""
    a, b, c = ground
    horizon = -(a * _vanishing_column(rig) + c) / b  # ground_plane returns b > 0 only
    h = rig.wide_hw[0]
    return bool(config.horizon[0] * h <= horizon <= config.horizon[1] * h)


def _edge_of_rows(d: np.ndarray, valid: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the median value and the median column of the first ``k`` valid pixels from the left
    (NaN for rows with fewer than ``ceil(k / 2)`` of them)."""
    rank = np.cumsum(valid, axis=1)
    rows, cols = np.nonzero(valid & (rank <= k))
    # the first k per row gathered into an (H, k) table: the medians then run over k columns, not W
    values, columns = np.full((d.shape[0], k), np.nan, np.float32), np.full((d.shape[0], k), np.nan, np.float32)
    values[rows, rank[rows, cols] - 1] = d[rows, cols]
    columns[rows, rank[rows, cols] - 1] = cols
    ok = np.isfinite(values).sum(axis=1) >= (k + 1) // 2
    value = np.full(d.shape[0], np.nan, np.float32)
    column = np.full(d.shape[0], np.nan, np.float32)
    if ok.any():
        value[ok] = np.nanmedian(values[ok], axis=1)
        column[ok] = np.nanmedian(columns[ok], axis=1)
    return value, column


def _bottom_profile(d: np.ndarray, valid: np.ndarray, sides: np.ndarray, rig: TeleWideRig,
                    config: StreetConfig) -> np.ndarray:
    """Per column, what stands at the bottom of the tele FOV's rows: the median of the column's lowest
    ``edge_matches`` matches inside the FOV, and the street sides' value in the FOV's last row beside it.
    Below the FOV, an upright object keeps that disparity until the ground comes nearer (the max of the
    two), which for the road itself is at once."""
    x0, y0, x1, y1 = rig.tele_rect
    profile = sides[y1 - 1].copy()
    fov = (valid & rig.tele_mask())[y0:y1, x0:x1]
    # the columns' lowest matches are the first ones of the transposed, upside-down FOV
    value, _ = _edge_of_rows(d[y0:y1, x0:x1][::-1].T, fov[::-1].T, config.edge_matches)
    profile[x0:x1] = value
    return profile


def street_sides(d: np.ndarray, valid: np.ndarray, ground: np.ndarray, rig: TeleWideRig,
                 config: StreetConfig) -> np.ndarray:
    """The continuation of the tele FOV's rows left and right of it in a street scene (:class:`StreetConfig`).

    Args:
        d: (H, W) centre disparity, wide px; valid: (H, W) bool, the measured pixels (the FOV's and the
            band's); ground: the ground plane (a, b, c) of :func:`ground_plane`.
    Returns:
        float32 (H, W): the continued value in the FOV's rows, left of each row's first match in the FOV
        (the columns left of the FOV and the strip inside it that the tele does not see) and right of the
        FOV's right edge; NaN elsewhere and in rows without enough matches near that edge.
    """
    h, w = d.shape
    x0, y0, x1, y1 = rig.tele_rect
    cx = _vanishing_column(rig)
    xs = np.arange(w, dtype=np.float32)[None, :]
    out = np.full((h, w), np.nan, np.float32)
    rows = np.arange(y0, y1)
    fov_valid = valid[y0:y1] & rig.tele_mask()[y0:y1]
    left_value, left_col = _edge_of_rows(d[y0:y1], fov_valid, config.edge_matches)
    right_value, right_col = _edge_of_rows(d[y0:y1, ::-1], valid[y0:y1, ::-1], config.edge_matches)
    right_col = w - 1 - right_col
    first_match = np.where(fov_valid.any(axis=1), fov_valid.argmax(axis=1), x0)[:, None]
    window = max(1, round(config.smooth_rows * (y1 - y0)))
    for value, col, side, edge in ((left_value, left_col, xs < first_match, x0),
                                   (right_value, right_col, xs >= x1, x1 - 1)):
        e, xe = value[:, None], col[:, None]
        ground_at_edge = ground[0] * xe + ground[1] * rows[:, None] + ground[2]
        road = (ground_at_edge > 0) & (e <= ground_at_edge + config.road_tol_px)
        with np.errstate(invalid="ignore", divide="ignore"):
            slope = np.where(road, 0.0, e / (xe - cx))
        at_edge = e + slope * (edge - xe)
        # each row's line voted on by its neighbours: a single row's edge value can be a wrong match, or
        # road where its neighbours are wall, and left alone it streaks the side
        slope, at_edge = (_running_nanmedian(v[:, 0], window)[:, None] for v in (slope, at_edge))
        out[y0:y1] = np.where(side, at_edge + slope * (xs - edge), out[y0:y1])
    return out


def _running_nanmedian(values: np.ndarray, window: int) -> np.ndarray:
    """The median of each entry's ``window`` neighbours (centred, edges repeated), ignoring NaN; NaN where
    a window holds no value."""
    if window <= 1:
        return values
    padded = np.pad(values, (window // 2, window - 1 - window // 2), mode="edge")
    windows = sliding_window_view(padded, window)
    out = np.full(len(values), np.nan, values.dtype)
    some = np.isfinite(windows).any(axis=1)
    out[some] = np.nanmedian(windows[some], axis=1)
    return out


# -- geodesic fill -------------------------------------------------------------------------------------

NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def _geodesic_graph(guide: np.ndarray, target: np.ndarray, sigma_color: float) -> sp.csr_matrix:
    """Directed 8-neighbour graph whose edges enter only ``target`` pixels (so the search never wanders
    through the valid centre); an edge costs step length * (1 + colour difference / sigma_color).

    Built directly in CSR form: node p's row lists its neighbours in the fixed order of ``NEIGHBOURS``, so
    no COO sort is needed (the graph build dominated the fill's time otherwise).
    """
    h, w = target.shape
    idx = np.arange(h * w).reshape(h, w)
    nbr = np.full((h, w, len(NEIGHBOURS)), -1, np.int64)
    cost = np.zeros((h, w, len(NEIGHBOURS)), np.float32)
    for k, (dy, dx) in enumerate(NEIGHBOURS):
        src = (slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx)))
        dst = (slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx)))
        diff = np.sqrt(((guide[src] - guide[dst]) ** 2).sum(axis=-1))
        nbr[src + (k,)] = np.where(target[dst], idx[dst], -1)
        cost[src + (k,)] = float(np.hypot(dy, dx)) * (1.0 + diff / sigma_color)
    keep = nbr >= 0
    indptr = np.concatenate([[0], np.cumsum(keep.reshape(h * w, -1).sum(axis=1))])
    return sp.csr_matrix((cost[keep], nbr[keep], indptr), shape=(h * w, h * w))


def geodesic_nearest(wide: np.ndarray, centre: np.ndarray, confidence: np.ndarray,
                     config: GeodesicConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every pixel, the value and confidence of the geodesically nearest centre pixel, and the distance.

    The search runs at ``config.scale`` and stops at the cut-off; results are up-sampled (nearest) to the
    input size.

    Returns:
        (value float32 (H, W), NaN beyond the cut-off; confidence float32 (H, W); distance float32 (H, W) in
         wide pixels, inf beyond the cut-off). Valid centre pixels have distance 0.
    """
    h, w = centre.shape
    sh, sw = max(2, round(h * config.scale)), max(2, round(w * config.scale))
    d_s = resize_map(centre, (sh, sw))
    c_s = np.nan_to_num(resize_map(np.where(np.isfinite(centre), confidence, np.nan), (sh, sw)))
    seeds = np.isfinite(d_s)
    guide = wide.astype(np.float32)
    if config.blur_px > 0:
        guide = cv2.GaussianBlur(guide, (0, 0), config.blur_px)
    guide = cv2.resize(guide, (sw, sh), interpolation=cv2.INTER_AREA)
    graph = _geodesic_graph(guide, ~seeds, config.sigma_color * config.scale)
    # the cost of a step is in working pixels; the cut-off is given in wide pixels
    dist, _, source = dijkstra(graph, directed=True, indices=np.flatnonzero(seeds), min_only=True,
                               return_predecessors=True, limit=config.cutoff_px * config.scale)
    reached = source >= 0
    val = np.full(sh * sw, np.nan, np.float32)
    conf = np.zeros(sh * sw, np.float32)
    val[reached] = d_s.ravel()[source[reached]]
    conf[reached] = c_s.ravel()[source[reached]]
    dist = np.where(reached, dist / config.scale, np.inf).astype(np.float32)
    up = [cv2.resize(a.reshape(sh, sw), (w, h), interpolation=cv2.INTER_NEAREST) for a in (val, conf, dist)]
    return up[0], up[1], up[2]


def geodesic_fill(wide: np.ndarray, centre: np.ndarray, rig: TeleWideRig,
                  confidence: np.ndarray | None = None, config: GeodesicConfig = GeodesicConfig(),
                  fallback: np.ndarray | None = None,
                  decay_px: float = 50.0, fallback_confidence: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Fill pixels without a centre value with the geodesically nearest centre value.

    Paths cost more across colour edges of the (blurred) wide image, so a region keeps the value of the
    centre pixels it is connected to by similar colour. Pixels farther than ``config.cutoff_px`` take
    ``fallback`` (e.g. :func:`background_planes`) or stay NaN if none is given.

    Args:
        wide: (H, W, 3) uint8 RGB; centre: (H, W) disparity, wide px, NaN = no estimate.
        confidence: optional (H, W) in [0, 1]; fallback: optional (H, W) disparity.
    Returns:
        (filled float32 (H, W); confidence float32 (H, W): the source's times exp(-distance / decay_px),
         ``fallback_confidence`` where the fallback was used, 0 where NaN). Valid centre pixels are unchanged.
    """
    _check_wide(wide, rig)
    d, c = _check_centre(centre, confidence, rig)
    if np.isfinite(d).any():
        val, conf, dist = geodesic_nearest(wide, d, c, config)
        conf = conf * np.exp(-dist / decay_px)
    else:  # no seeds: nothing to search from
        val, conf = np.full(d.shape, np.nan, np.float32), np.zeros(d.shape, np.float32)
    val, conf = _apply_fallback(val, conf, fallback, fallback_confidence)
    return _keep_centre(d, c, val, conf)


# -- FGS fill ------------------------------------------------------------------------------------------

def fgs_fill(wide: np.ndarray, centre: np.ndarray, rig: TeleWideRig, confidence: np.ndarray | None = None,
             config: FgsFillConfig = FgsFillConfig(), fallback: np.ndarray | None = None,
             fallback_confidence: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Fill pixels without a centre value by confidence-weighted FGS: ``FGS(d * c) / FGS(c)``.

    Where the propagated confidence ``FGS(c)`` is below ``config.min_support``, ``fallback`` is used (or
    NaN if none). Shapes as in :func:`geodesic_fill`; the filled confidence is ``FGS(c)`` clipped to [0, 1].
    """
    _check_wide(wide, rig)
    d, c = _check_centre(centre, confidence, rig)
    val, support = fgs_normalised(wide, d, c, config.lam, config.sigma_color)
    val = np.where(support >= config.min_support, val, np.nan)
    val, conf = _apply_fallback(val, np.clip(support, 0, 1), fallback, fallback_confidence)
    return _keep_centre(d, c, val, conf)


# -- the combination -----------------------------------------------------------------------------------

def complete_surround(wide: np.ndarray, centre: np.ndarray, confidence: np.ndarray | None, rig: TeleWideRig,
                      config: CompletionConfig = CompletionConfig()) -> tuple[np.ndarray, np.ndarray]:
    """A dense full-FOV disparity map from a centre estimate, with the method of ``config``.

    Valid centre pixels keep their value and confidence; every other pixel (the surround and the centre's
    holes) is filled by the method, fitted and seeded on the measured pixels only; then, when
    ``config.centre_holes`` is not 'method', the holes inside the tele FOV are replaced by :func:`fill_centre_holes`.

    Args:
        wide: (H, W, 3) uint8 RGB wide image, (H, W) = rig.wide_hw.
        centre: (H, W) float disparity, wide px, NaN = no estimate (e.g. :func:`classical_stereo`'s output).
        confidence: (H, W) in [0, 1] or None (1 wherever ``centre`` is finite).
    Returns:
        (disparity float32 (H, W), finite everywhere when the centre has enough valid pixels -- all NaN when
         it has none; confidence float32 (H, W) in [0, 1]).
    """
    _check_wide(wide, rig)
    d, c = _check_centre(centre, confidence, rig)
    street = _street(d, c, rig, config.planes)
    out, conf = _complete_with_method(wide, d, c, rig, config, street)
    if config.centre_holes != "method":
        # after the method, which fits its planes and seeds its fill on measured values only
        closed, closed_conf = fill_centre_holes(
            d, c, rig, config.decay_px, background=config.centre_holes == "background",
            strip=_hidden_strip(street[1], rig, config.planes.street))
        use = ~np.isfinite(d) & np.isfinite(closed)
        out, conf = np.where(use, closed, out), np.where(use, closed_conf, conf)
    return out.astype(np.float32), conf.astype(np.float32)


def _complete_with_method(wide: np.ndarray, d: np.ndarray, c: np.ndarray, rig: TeleWideRig,
                          config: CompletionConfig,
                          street: tuple[np.ndarray | None, np.ndarray | None]) -> tuple[np.ndarray, np.ndarray]:
    if config.method == "row":
        return row_fill(d, rig, c, config.decay_px)
    planes = _background_planes(d, c, rig, config.planes, street)
    if not np.isfinite(planes).all():  # too few centre points for planes: the row fill always works
        planes, _ = row_fill(d, rig, c, config.decay_px)
    if config.method == "planes":
        return _keep_centre(d, c, planes, config.plane_confidence)
    if config.method == "geodesic":
        return geodesic_fill(wide, d, rig, c, config.geodesic, planes, config.decay_px,
                             config.plane_confidence)
    return fgs_fill(wide, d, rig, c, config.fgs, planes, config.plane_confidence)
