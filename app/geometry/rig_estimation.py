"""Where is the tele? The tele-to-wide map of a rig, estimated from one wide/tele pair (``rig=auto``).

Model and assumptions (docs/rig.md has the long form):

* The pair is **rectified**: the baseline is horizontal, so a scene point's tele position differs from
  where the map at infinity sends it only *horizontally*, by its disparity (``app.geometry.tele_mapping``):
  ``x_wide = H_x(u, v) + d`` and ``y_wide = H_y(u, v)`` exactly, for every depth.
* The tele differs from the nominal rig by a **similarity**: a zoom that is not exactly the nominal one
  (module tolerance, autofocus), a roll of a fraction of a degree and an offset of a few pixels.
* Hence the **vertical coordinate carries no parallax**, and ``y = a (u - uc) + b (v - vc) + cy`` with
  ``a = s sin(theta)``, ``b = s cos(theta)`` is linear in (a, b, cy): scale, roll and vertical offset are
  fitted from the matches' y coordinates alone, by RANSAC and least squares, whatever the scene's depth.
* The **horizontal offset at infinity is not observable** from one pair: moving the tele right by t px
  moves every disparity by -t px and explains the matches equally well. It is taken from the client
  (``tele_x0``, the rectangle's left edge at infinity, or the centre of a ``tele_rect`` it passes, e.g. a
  saved per-device calibration), else from the nominal centred rig. The scene overrides it only where it
  *proves* it wrong: disparities cannot be negative, so a cluster of matches that would need one is the
  far scene seen with a wrong offset, and the tele is moved left until that cluster sits at disparity 0
  (:func:`_infinity_shift_px`). A tele too far right looks like a nearer scene and is not detectable.
* A homography whose rows add keystone about the tele centre (small tele pitch and yaw) is fitted the
  same way, from y alone, and chosen only when it fits clearly better (an F test) and moves a corner row
  by a pixel and a half; its x row follows its y row as a small rotation's does, because the x row's own
  terms are not observable under parallax either.

Features are ORB (or SIFT) keypoints matched tele -> wide with a ratio test, inside a window that the
nominal rig and the search ranges allow, then re-matched inside a narrow window around the first fit;
the rows are then measured to a tenth of a pixel by correlating small patches (:func:`_refine_subpixel`).
The estimate is refused (:class:`~app.geometry.rig.RigUnreliable`, via :func:`require_reliable`) when it
is not determined well enough to put the rows right: too few features or consistent matches (textureless
or repetitive images), matched points that do not look alike up close (unrelated images), a residual
above ``max_residual_px``, matches spanning too little of the tele, or a predicted 1-sigma error of the
rectangle's top/bottom edges, scale or roll above the limits. Never a silent guess.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace

import cv2
import numpy as np

from app.geometry.rig import RigError, RigUnreliable, TeleWideRig
from app.geometry.tele_mapping import (apply_map, map_centre_scale_rotation, map_corners_px, map_distance_px,
                                       map_rect_px, rectified_rig, rectify_tele, rig_tele_to_wide,
                                       similarity_tele_to_wide, tele_centre_px)

DETECTORS = ("orb", "sift")


@dataclass(frozen=True)
class RigEstimationConfig:
    """How the tele is found and when the answer is trusted. Sizes in wide pixels unless named otherwise.

    The reliability limits were chosen on the real train split of ``../shared/realstereo`` with perturbed
    rigs (benchmarks/rig_bench.py --split train; docs/rig.md), never on the validation scenes.

    Attributes:
        detector: 'orb' (fast, the default) or 'sift'.
        max_features_wide, max_features_tele: keypoints kept per image.
        first_pass_tele: the strongest tele keypoints matched in the wide first-pass window.
        fast_threshold: ORB's FAST threshold; lower finds corners in flatter images.
        orb_levels: ORB's pyramid levels. One is enough: the tele is first resampled to the wide scale,
            and the search ranges stay well inside what one level's descriptors tolerate.
        ratio: Lowe's ratio test between the best and second-best descriptor distance in the window.
        max_hamming: an ORB match alone in its window is kept when its distance is at most this (bits).
        search_scale: the true zoom may differ from the nominal one by this fraction.
        search_rotation_deg: the largest roll searched.
        search_shift_frac: the largest vertical and horizontal offset searched, as a fraction of the
            nominal rectangle's height (vertical) and width (horizontal).
        max_disparity_frac: the largest disparity searched, as a fraction of the wide width.
        ransac_iterations, seed: RANSAC draws of three matches, seeded so an answer is repeatable.
        inlier_px: a match is consistent when its vertical residual is at most this.
        rematch_px: half-height of the narrow window of the second matching pass.
        refine: correlate patches around the consistent matches for sub-pixel rows (at most
            ``max_refined`` of them, spread over the tele image).
        patch_radius, patch_search: the patch half-side and the search half-range of that step (px).
        patch_min_std, patch_min_ncc: a patch flatter than this grey-level std, or a correlation peak
            below this, is not used.
        refined_inlier_px: the consistency threshold on the sub-pixel rows.
        model_band_px: matches within this of the first (keypoint) fit are measured to sub-pixel rows and
            can decide between the similarity and the homography.
        keystone_min_f, keystone_min_px: the homography is chosen when its F statistic against the
            similarity (robust costs on the same points) is at least this and it moves a tele corner's row
            by at least this many px.
        min_coverage: the consistent matches must span at least this share of the tele's width and height.
        patch_min_curvature_ratio: the correlation peak's flatter direction must curve at least this
            much of its steeper one (else the patch is an edge, ambiguous along itself).
        min_inliers: fewer consistent matches than this is no estimate.
        max_residual_px: the RMS vertical residual of the consistent matches above which it is refused.
        max_edge_sigma_px, max_scale_sigma, max_rotation_sigma_deg: the largest predicted 1-sigma error of
            the rectangle's top and bottom edges (wide px), of the scale (relative) and of the roll.
        infinity_min_matches, infinity_share, infinity_cluster_px: a cluster of at least this many and
            this share of the consistent matches, within this many px of each other, at the low end of
            the disparities, is the far scene (:func:`_infinity_shift_px`).
        infinity_tolerance_px: a cluster above minus this proves nothing (keypoints are whole pixels).
        keep_nominal_px: an estimate that moves no tele corner by more than this from the nominal rig keeps
            the nominal rig and the tele as it is (:func:`auto_rig`): resampling would cost more than it fixes.
    """

    detector: str = "orb"
    max_features_wide: int = 1500
    max_features_tele: int = 1000
    first_pass_tele: int = 300
    fast_threshold: int = 8
    orb_levels: int = 1
    ratio: float = 0.85
    max_hamming: int = 48
    search_scale: float = 0.08
    search_rotation_deg: float = 2.0
    search_shift_frac: float = 0.10
    max_disparity_frac: float = 0.3
    ransac_iterations: int = 300
    seed: int = 0
    inlier_px: float = 1.0
    rematch_px: float = 2.0
    refine: bool = True
    max_refined: int = 400
    patch_radius: int = 5
    patch_search: int = 3
    patch_min_std: float = 4.0
    patch_min_ncc: float = 0.7
    refined_inlier_px: float = 0.5
    model_band_px: float = 3.0
    keystone_min_f: float = 30.0
    keystone_min_px: float = 1.5
    min_coverage: float = 0.3
    patch_min_curvature_ratio: float = 0.2
    min_inliers: int = 30
    max_residual_px: float = 0.35
    max_edge_sigma_px: float = 0.3
    max_scale_sigma: float = 0.001
    max_rotation_sigma_deg: float = 0.03
    infinity_min_matches: int = 10
    infinity_share: float = 0.05
    infinity_cluster_px: float = 2.0
    infinity_tolerance_px: float = 1.5
    keep_nominal_px: float = 0.5

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise RigError(f"detector must be one of {', '.join(DETECTORS)}, got {self.detector!r}")
        if not (0 < self.ratio <= 1 and self.inlier_px > 0 and self.min_inliers >= 3):
            raise RigError(f"invalid rig estimation config {self}")


@dataclass(frozen=True)
class RigEstimate:
    """The estimated tele-to-wide map and how far to trust it.

    Attributes:
        tele_to_wide: the 3x3 map at infinity, row-major, tele px -> wide px (``tele_mapping``).
        wide_hw, tele_hw: the image sizes it was estimated on.
        model: 'similarity' or 'homography' (the similarity left a large structured residual; the config's
            keystone_min_f and keystone_min_px).
        x_source: where the horizontal offset came from: 'nominal' (the centred rig), 'client'
            (tele_x0 or tele_rect) or 'scene' (points at infinity proved the nominal one wrong).
        matches: descriptor matches that passed the ratio test; inliers: those the fit explains.
        residual_px: RMS vertical residual of the inliers (their sub-pixel rows), wide px.
        similarity_residual_px: the same for the similarity when a homography was chosen.
        sigma: predicted 1-sigma errors: 'edge_px' (top/bottom edge), 'scale' (relative), 'rotation_deg'.
        reliable: whether every limit of the config holds; reason: why not ('' when reliable).
        time_ms: estimation time.
    """

    tele_to_wide: tuple[float, ...]
    wide_hw: tuple[int, int]
    tele_hw: tuple[int, int]
    model: str
    x_source: str
    matches: int
    inliers: int
    residual_px: float
    similarity_residual_px: float
    sigma: dict[str, float] = field(default_factory=dict)
    reliable: bool = True
    reason: str = ""
    time_ms: float = 0.0

    @property
    def H(self) -> np.ndarray:
        return np.asarray(self.tele_to_wide, np.float64).reshape(3, 3)

    @property
    def centre_px(self) -> tuple[float, float]:
        return map_centre_scale_rotation(self.H, self.tele_hw)[0]

    @property
    def scale(self) -> float:
        """Wide pixels per tele pixel at the tele centre."""
        return map_centre_scale_rotation(self.H, self.tele_hw)[1]

    @property
    def rotation_deg(self) -> float:
        return map_centre_scale_rotation(self.H, self.tele_hw)[2]

    @property
    def zoom(self) -> float:
        """Wide FOV over tele FOV along x, as :attr:`TeleWideRig.zoom`."""
        return self.wide_hw[1] / (self.scale * self.tele_hw[1])

    @property
    def rect_px(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) in wide px, unrounded, half-open convention: the tele FOV with its roll undone."""
        return map_rect_px(self.H, self.tele_hw)

    def corners_px(self) -> np.ndarray:
        """(4, 2) wide-pixel corners of the tele FOV as estimated (rolled), clockwise from top-left."""
        return map_corners_px(self.H, self.tele_hw)

    def to_dict(self) -> dict:
        """The JSON view the API and the CLI print (X-Tele-Rig, format=json)."""
        d = asdict(self)
        d.pop("tele_to_wide")
        d.update(tele_to_wide=[round(v, 9) for v in self.tele_to_wide], centre_px=[round(v, 3) for v in self.centre_px],
                 scale=round(self.scale, 6), zoom=round(self.zoom, 5), rotation_deg=round(self.rotation_deg, 4),
                 rect_px=[round(v, 2) for v in self.rect_px],
                 corners_px=[[round(float(x), 2), round(float(y), 2)] for x, y in self.corners_px()],
                 residual_px=round(self.residual_px, 4), similarity_residual_px=round(self.similarity_residual_px, 4),
                 sigma={k: round(v, 6) for k, v in self.sigma.items()}, time_ms=round(self.time_ms, 2))
        return d


# -- features ---------------------------------------------------------------------------------------
def _grey(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        return img if img.dtype == np.uint8 else np.clip(img, 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)


def _detector(config: RigEstimationConfig, n: int):
    if config.detector == "sift":
        return cv2.SIFT_create(n)
    return cv2.ORB_create(n, scaleFactor=1.2, nlevels=config.orb_levels, edgeThreshold=15, patchSize=15,
                          fastThreshold=config.fast_threshold)


def _features(grey: np.ndarray, config: RigEstimationConfig, n: int):
    """(xy (N, 2) float64 in the image's pixels, descriptors, responses (N,)) of one image."""
    kps, desc = _detector(config, n).detectAndCompute(grey, None)
    if desc is None or not kps:
        return np.zeros((0, 2)), None, np.zeros(0)
    return np.array([k.pt for k in kps], np.float64), desc, np.array([k.response for k in kps])


def _window_mask(x_pred: np.ndarray, y_pred: np.ndarray, half_h: np.ndarray, left: np.ndarray, right: float,
                 wx: np.ndarray, wy_sorted: np.ndarray) -> np.ndarray:
    """(Nt, Nw) uint8, 1 where wide keypoint j may match tele keypoint i: |wy_j - y_pred_i| <= half_h_i and
    -left_i <= wx_j - x_pred_i <= right. The wide keypoints are sorted by y, so each tele keypoint's rows are
    one index range and only those pairs are tested (a dense test would be mostly wasted on other rows)."""
    lo = np.searchsorted(wy_sorted, y_pred - half_h, side="left")
    hi = np.searchsorted(wy_sorted, y_pred + half_h, side="right")
    counts = np.maximum(hi - lo, 0)
    ti = np.repeat(np.arange(len(y_pred)), counts)
    wi = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts - lo, counts)
    dx = wx[wi] - x_pred[ti]
    ok = (dx >= -left[ti]) & (dx <= right)
    mask = np.zeros((len(y_pred), len(wx)), np.uint8)
    mask[ti[ok], wi[ok]] = 1
    return mask


def _match(desc_t, desc_w, allowed: np.ndarray, config: RigEstimationConfig) -> tuple[np.ndarray, np.ndarray]:
    """Indices (tele, wide) of the matches that pass the ratio test among the ``allowed`` (Nt, Nw) uint8 pairs."""
    if desc_t is None or desc_w is None or not allowed.any():
        return np.zeros(0, int), np.zeros(0, int)
    norm = cv2.NORM_L2 if config.detector == "sift" else cv2.NORM_HAMMING
    knn = cv2.BFMatcher(norm).knnMatch(desc_t, desc_w, k=2, mask=allowed)
    ti, wi = [], []
    for m in knn:
        if not m:
            continue
        if len(m) == 2:
            ok = m[0].distance < config.ratio * m[1].distance
        else:  # alone in its window: keep it only when the descriptors really agree
            ok = config.detector == "orb" and m[0].distance <= config.max_hamming
        if ok:
            ti.append(m[0].queryIdx)
            wi.append(m[0].trainIdx)
    return np.asarray(ti, int), np.asarray(wi, int)


# -- the vertical fit -------------------------------------------------------------------------------
def _fit_rows(du: np.ndarray, dv: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Least-squares (a, b, cy) of y = a du + b dv + cy."""
    A = np.stack([du, dv, np.ones_like(du)], axis=1)
    if w is not None:
        A, y = A * w[:, None], y * w
    return np.linalg.lstsq(A, y, rcond=None)[0]


def _ransac_rows(du, dv, y, s0: float, config: RigEstimationConfig) -> np.ndarray:
    """RANSAC over triples of matches for (a, b, cy), keeping only models inside the search ranges;
    returns the inlier mask of the best one (all False when none)."""
    n = len(y)
    if n < 3:
        return np.zeros(n, bool)
    rng = np.random.default_rng(config.seed)
    idx = rng.integers(0, n, size=(config.ransac_iterations, 3))
    idx = idx[(idx[:, 0] != idx[:, 1]) & (idx[:, 0] != idx[:, 2]) & (idx[:, 1] != idx[:, 2])]
    A = np.stack([du[idx], dv[idx], np.ones(idx.shape)], axis=2)  # (K, 3, 3)
    det = np.linalg.det(A)
    good = np.abs(det) > 1e-6 * (np.abs(du).max() * np.abs(dv).max() + 1)
    if not good.any():
        return np.zeros(n, bool)
    p = np.linalg.solve(A[good], y[idx][good][..., None])[..., 0]  # (K', 3)
    s = np.hypot(p[:, 0], p[:, 1])
    rot = np.degrees(np.arctan2(p[:, 0], p[:, 1]))
    plausible = (np.abs(s / s0 - 1) <= config.search_scale) & (np.abs(rot) <= config.search_rotation_deg)
    if not plausible.any():
        return np.zeros(n, bool)
    p = p[plausible]
    r = np.abs(y[None, :] - (p[:, :1] * du[None] + p[:, 1:2] * dv[None] + p[:, 2:3]))
    # MSAC: prefer the model that fits its inliers tightest among those with as many
    cost = np.minimum(r, config.inlier_px) ** 2
    return r[int(np.argmin(cost.sum(axis=1)))] <= config.inlier_px


def _refine_rows(du, dv, y, inl: np.ndarray, threshold_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Least squares on the inliers, re-selecting those within ``threshold_px``, until they settle;
    returns (params, inliers)."""
    p = _fit_rows(du[inl], dv[inl], y[inl])
    for _ in range(5):
        new = np.abs(y - (p[0] * du + p[1] * dv + p[2])) <= threshold_px
        if new.sum() < 3 or np.array_equal(new, inl):
            break
        inl = new
        p = _fit_rows(du[inl], dv[inl], y[inl])
    return p, inl


def _row_sigmas(du, dv, rms: float, tele_hw: tuple[int, int], s: float) -> dict[str, float]:
    """Predicted 1-sigma errors of the fit from its design: edges in wide px, scale relative, roll deg."""
    A = np.stack([du, dv, np.ones_like(du)], axis=1)
    try:
        cov = np.linalg.inv(A.T @ A) * max(rms, 0.05) ** 2  # 0.05 px: keypoints are never better than that
    except np.linalg.LinAlgError:
        return {"edge_px": math.inf, "scale": math.inf, "rotation_deg": math.inf}
    half_h = tele_hw[0] / 2.0
    edge_var = max(cov[2, 2] + half_h ** 2 * cov[1, 1] - 2 * half_h * abs(cov[1, 2]), 0.0)
    return {"edge_px": math.sqrt(edge_var), "scale": math.sqrt(cov[1, 1]) / s,
            "rotation_deg": math.degrees(math.sqrt(cov[0, 0]) / s)}


def _fit_keystone(du, dv, y, p_sim: np.ndarray, threshold_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows with keystone about the tele centre, y = cy + (a du + b dv) / (g du + h dv + 1), by iterated
    linear least squares from the similarity (a, b, cy); returns ((a, b, cy, g, h), inliers).

    Multiplying out, Y (1 + g du + h dv) = a du + b dv with Y = y - cy is linear in (a, b, g, h); cy is
    re-centred each round by a constant term."""
    q = np.array([p_sim[0], p_sim[1], p_sim[2], 0.0, 0.0])
    inl = np.abs(y - (p_sim[0] * du + p_sim[1] * dv + p_sim[2])) <= 3 * threshold_px
    scale = max(float(np.abs(du).max()), float(np.abs(dv).max()), 1.0)  # conditioning: g, h are ~1e-5
    for _ in range(6):
        if inl.sum() < 5:
            break
        Y = y - q[2]
        den = q[3] * du + q[4] * dv + 1
        A = np.stack([du, dv, np.ones_like(du), -du * Y / scale, -dv * Y / scale], axis=1)[inl]
        sol = np.linalg.lstsq(A / den[inl, None], Y[inl] / den[inl], rcond=None)[0]
        q = np.array([sol[0], sol[1], q[2] + sol[2], sol[3] / scale, sol[4] / scale])
        inl = np.abs(y - _keystone_rows(q, du, dv)) <= threshold_px
    return q, inl


def _infinity_shift_px(disparities_px: np.ndarray, config: RigEstimationConfig) -> float | None:
    """The horizontal correction, wide px, that the scene proves the assumed offset needs, or None.

    Disparities cannot be negative. Single matches with a negative one are common and prove nothing
    (a descriptor matched the wrong copy of a repeated structure on the right row), but they scatter; a
    *cluster* of them, ``infinity_min_matches`` and ``infinity_share`` of all within
    ``infinity_cluster_px`` of each other, at the low end, is the far scene seen with a wrong offset.
    The correction moves that cluster to disparity 0.
    """
    d = np.sort(np.asarray(disparities_px, np.float64))
    need = max(config.infinity_min_matches, math.ceil(config.infinity_share * len(d)))
    if len(d) < need:
        return None
    ends = np.searchsorted(d, d + config.infinity_cluster_px, side="right")
    dense = np.flatnonzero(ends - np.arange(len(d)) >= need)
    if dense.size == 0:
        return None
    i = int(dense[0])
    edge = float(np.median(d[i:ends[i]]))
    return edge if edge < -config.infinity_tolerance_px else None


def _keystone_rows(q: np.ndarray, du: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """Wide rows of tele points (centred coordinates) under keystone parameters (a, b, cy, g, h)."""
    return q[2] + (q[0] * du + q[1] * dv) / (q[3] * du + q[4] * dv + 1)


def _similarity_map(p: np.ndarray, cx: float, tele_hw: tuple[int, int]) -> np.ndarray:
    """The map of row parameters (a, b, cy) = (s sin t, s cos t, cy) with the horizontal centre ``cx``."""
    return similarity_tele_to_wide((cx, float(p[2])), math.hypot(p[0], p[1]),
                                   math.degrees(math.atan2(p[0], p[1])), tele_hw)


def _keystone_map(q: np.ndarray, cx: float, tele_hw: tuple[int, int]) -> np.ndarray:
    """The homography of keystone row parameters (a, b, cy, g, h), about the tele centre, which it sends to
    (``cx``, cy); its x row follows its y row as a small rotation's does (the module docstring)."""
    a, b, cy, g, h = (float(v) for v in q)
    uc, vc = tele_centre_px(tele_hw)
    H = (np.array([[1.0, 0, cx], [0, 1.0, cy], [0, 0, 1.0]]) @ np.array([[b, -a, 0.0], [a, b, 0.0], [g, h, 1.0]])
         @ np.array([[1.0, 0, -uc], [0, 1.0, -vc], [0, 0, 1.0]]))
    return H / H[2, 2]


def _rms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(r ** 2))) if r.size else math.inf


def _refine_subpixel(gw: np.ndarray, gt: np.ndarray, H: np.ndarray, tele_uv: np.ndarray, wide_xy: np.ndarray,
                     config: RigEstimationConfig) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel wide rows of matched tele points, by correlating small patches.

    Keypoints sit on whole pixels of their pyramid level, which leaves a quarter to half a pixel of noise
    and a scene-dependent bias in y. With the tele resampled through the first fit ``H``, each tele
    patch has the wide image's scale and roll, so zero-mean normalised cross-correlation over a few
    pixels around the matched wide keypoint finds the remaining offset to about a tenth of a pixel.

    Args:
        gw: (H, W) grey wide image; gt: (h, w) grey tele image; H: 3x3 map from gt's pixels to wide px.
        tele_uv: (N, 2) tele points in gt's pixels; wide_xy: (N, 2) their matched wide keypoints (x, y).
    Returns:
        (y_wide (N,) float64, the refined wide row of each tele point, NaN where not refined; ok (N,)
        bool, where the correlation peak was clear and inside the search window).
    """
    half, search = config.patch_radius, config.patch_search
    side, span = 2 * half + 1, 2 * (half + search) + 1
    n = len(tele_uv)
    x_inf, y_inf = apply_map(H, tele_uv[:, 0], tele_uv[:, 1])
    # Every tele patch in one remap: patch pixel (i, j) is the wide-frame point (x_inf - half + j,
    # y_inf - half + i) at infinity, sent back into the tele by H^-1.
    off = np.arange(side, dtype=np.float64) - half
    gx = x_inf[:, None, None] + off[None, None, :]
    gy = y_inf[:, None, None] + off[None, :, None]
    Hinv = np.linalg.inv(H)
    den = Hinv[2, 0] * gx + Hinv[2, 1] * gy + Hinv[2, 2]
    mx = ((Hinv[0, 0] * gx + Hinv[0, 1] * gy + Hinv[0, 2]) / den).astype(np.float32).reshape(n * side, side)
    my = ((Hinv[1, 0] * gx + Hinv[1, 1] * gy + Hinv[1, 2]) / den).astype(np.float32).reshape(n * side, side)
    patches = cv2.remap(gt, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(n, side, side)
    # The wide windows: around the matched keypoint's column (the disparity is unknown; the keypoint
    # found it) and the first fit's row, +-search px in both.
    Hh, W = gw.shape
    wx = np.rint(wide_xy[:, 0]).astype(int)
    wy = np.rint(y_inf).astype(int)
    inside = (wx - half - search >= 0) & (wy - half - search >= 0) & (wx + half + search < W) & (wy + half + search < Hh)
    y_out, ok = np.full(n, np.nan), np.zeros(n, bool)
    idx = np.flatnonzero(inside)
    if idx.size == 0:
        return y_out, ok
    r = np.arange(span) - half - search
    win = gw[(wy[idx, None] + r)[:, :, None], (wx[idx, None] + r)[:, None, :]].astype(np.float32)
    P = patches[idx].astype(np.float32)
    P -= P.mean(axis=(1, 2), keepdims=True)
    p_norm = np.sqrt((P ** 2).sum(axis=(1, 2)))
    k = 2 * search + 1
    # Zero-mean NCC at every offset: P sums to zero, so sum(W P) needs no window mean, and each window's
    # variance comes from box sums of W and W^2 (integral images).
    num = np.empty((idx.size, k, k), np.float32)
    for oy in range(k):
        for ox in range(k):
            num[:, oy, ox] = np.einsum("nab,nab->n", win[:, oy:oy + side, ox:ox + side], P)
    w64 = win.astype(np.float64)
    box = []
    for img in (w64, w64 ** 2):
        ii = np.zeros((idx.size, span + 1, span + 1))
        ii[:, 1:, 1:] = img.cumsum(1).cumsum(2)
        box.append(ii[:, side:, side:] - ii[:, :-side, side:] - ii[:, side:, :-side] + ii[:, :-side, :-side])
    w_var = np.maximum(box[1] - box[0] ** 2 / (side * side), 1e-6)
    ncc = (num / np.maximum(p_norm[:, None, None] * np.sqrt(w_var), 1e-6)).astype(np.float32)
    flat = ncc.reshape(idx.size, -1).argmax(axis=1)
    py, px = flat // k, flat % k
    rows = np.arange(idx.size)
    peak = ncc[rows, py, px]
    interior = (py > 0) & (py < k - 1) & (px > 0) & (px < k - 1)
    pyc, pxc = np.clip(py, 1, k - 2), np.clip(px, 1, k - 2)
    z = np.stack([ncc[rows, pyc + dy_, pxc + dx_] for dy_ in (-1, 0, 1) for dx_ in (-1, 0, 1)], 1).reshape(-1, 3, 3)
    # A quadratic through the 3x3 neighbourhood of the peak, solved for x and y together: a y taken at
    # the best whole-pixel column would be biased along any slanted structure.
    gx, gy = (z[:, 1, 2] - z[:, 1, 0]) / 2, (z[:, 2, 1] - z[:, 0, 1]) / 2
    hxx, hyy = z[:, 1, 2] - 2 * z[:, 1, 1] + z[:, 1, 0], z[:, 2, 1] - 2 * z[:, 1, 1] + z[:, 0, 1]
    hxy = (z[:, 2, 2] - z[:, 2, 0] - z[:, 0, 2] + z[:, 0, 0]) / 4
    det = hxx * hyy - hxy ** 2
    # A clear maximum in both directions; an edge (one flat direction: the aperture problem) says
    # nothing reliable about its own row and is dropped.
    half_tr = (hxx + hyy) / 2
    root = np.sqrt(np.maximum(half_tr ** 2 - det, 0))
    flat_dir, steep_dir = half_tr + root, half_tr - root  # the Hessian's eigenvalues, both < 0 at a maximum
    peaked = (det > 0) & (hxx < 0) & (flat_dir <= config.patch_min_curvature_ratio * steep_dir)
    safe = np.where(det > 0, det, 1)
    ox = np.where(det > 0, -(hyy * gx - hxy * gy) / safe, 0)
    oy = np.where(det > 0, -(hxx * gy - hxy * gx) / safe, 0)
    good = interior & peaked & (peak >= config.patch_min_ncc) & (p_norm / side >= config.patch_min_std) & (
        np.abs(ox) < 1) & (np.abs(oy) < 1)
    # The patch centre holds the tele point; at window row py it sits at wide row wy - search + py.
    y_out[idx] = wy[idx] - search + pyc + oy
    ok[idx] = good
    return y_out, ok


# -- the estimate -----------------------------------------------------------------------------------
def estimate_rig(wide: np.ndarray, tele: np.ndarray, prior: TeleWideRig, tele_x0_px: float | None = None,
                 config: RigEstimationConfig = RigEstimationConfig(), x_from_client: bool = False) -> RigEstimate:
    """The tele-to-wide map of a pair, from its features (see the module docstring for the model).

    Args:
        wide: (H, W, 3) or (H, W) uint8 wide image; (H, W) = prior.wide_hw.
        tele: (h, w, 3) or (h, w) uint8 tele image; (h, w) = prior.tele_hw.
        prior: the nominal rig (centred from the zoom, or the client's tele_rect): the search is centred
            on it and, unless ``tele_x0_px`` is given, its horizontal centre is the horizontal offset.
        tele_x0_px: the left edge of the tele FOV at infinity, wide px (a calibration), or None.
        x_from_client: the prior itself came from the client (its tele_rect), so x_source says 'client'.
    Returns:
        a :class:`RigEstimate`, ``reliable`` False with a ``reason`` when a limit fails (never raises for
        that; :func:`require_reliable` does).
    """
    t0 = time.perf_counter()
    if wide.shape[:2] != tuple(prior.wide_hw) or tele.shape[:2] != tuple(prior.tele_hw):
        raise RigError(f"images {wide.shape[:2]} / {tele.shape[:2]} do not match the prior rig "
                       f"{prior.wide_hw} / {prior.tele_hw}")
    Hh, W = prior.wide_hw
    th, tw = prior.tele_hw
    uc, vc = tele_centre_px(prior.tele_hw)
    H0 = rig_tele_to_wide(prior)
    s0 = float(H0[0, 0])
    cx0, cy0 = H0[0, 2] + s0 * uc, H0[1, 2] + s0 * vc
    if tele_x0_px is not None:  # the left edge at infinity; the centre follows from the width
        cx0 = float(tele_x0_px) - 0.5 + s0 * tw / 2.0
    rh, rw = s0 * th, s0 * tw

    # Tele keypoints at about wide scale, so the descriptors compare like with like.
    gt = _grey(tele)
    f = min(1.0, s0)
    small = cv2.resize(gt, (max(8, round(tw * f)), max(8, round(th * f))), interpolation=cv2.INTER_AREA) \
        if f < 0.9 else gt
    kx, ky = small.shape[1] / tw, small.shape[0] / th  # keypoint-image px per tele px
    pt, dt, strength = _features(small, config, config.max_features_tele)
    u, v = (pt[:, 0] + 0.5) / kx - 0.5, (pt[:, 1] + 0.5) / ky - 0.5
    du, dv = u - uc, v - vc

    # Wide keypoints only where the tele can land.
    gw = _grey(wide)
    my = config.search_shift_frac * rh + config.search_scale * rh / 2 + math.sin(
        math.radians(config.search_rotation_deg)) * rw / 2 + 2
    mx = config.search_shift_frac * rw + config.search_scale * rw / 2 + 2
    ya, yb = max(0, int(cy0 - rh / 2 - my)), min(Hh, int(math.ceil(cy0 + rh / 2 + my)) + 1)
    xa, xb = max(0, int(cx0 - rw / 2 - mx)), min(W, int(math.ceil(cx0 + rw / 2 + mx + config.max_disparity_frac * W)) + 1)
    # detect on the crop only (a mask would still scan the whole image), then back to wide pixels
    pw, dw, _ = _features(np.ascontiguousarray(gw[ya:yb, xa:xb]), config, config.max_features_wide)
    pw = pw + np.array([xa, ya], np.float64)
    order = np.argsort(pw[:, 1], kind="stable")  # sorted by row: each matching window is an index range
    pw = pw[order]
    dw = dw[order] if dw is not None else None

    def failed(reason: str, matches: int = 0, inliers: int = 0) -> RigEstimate:
        return RigEstimate(tuple(H0.ravel()), tuple(prior.wide_hw), tuple(prior.tele_hw), "similarity",
                           "client" if (x_from_client or tele_x0_px is not None) else "nominal", matches, inliers,
                           math.inf, math.inf, {}, False, reason, (time.perf_counter() - t0) * 1000)

    if len(pt) < config.min_inliers or len(pw) < config.min_inliers:
        return failed(f"only {min(len(pt), len(pw))} features in the "
                      f"{'tele' if len(pt) < len(pw) else 'wide'} image (at least {config.min_inliers} "
                      "needed): the images look textureless, too dark, too blurred or too small")

    # First pass: the window the search ranges allow around the nominal rig.
    xp, yp = cx0 + s0 * du, cy0 + s0 * dv
    gate_y = config.search_shift_frac * rh + config.search_scale * np.abs(s0 * dv) + math.sin(
        math.radians(config.search_rotation_deg)) * np.abs(s0 * du) + 2
    gate_x = config.search_shift_frac * rw + config.search_scale * np.abs(s0 * du) + 2
    max_dx = config.max_disparity_frac * W
    # Only the strongest tele keypoints in this wide window: enough for RANSAC's three parameters, and
    # the window's pairs are most of the matching's cost. All of them come back in the narrow second pass.
    first = np.sort(np.argsort(-strength, kind="stable")[:config.first_pass_tele])
    mask = np.zeros((len(pt), len(pw)), np.uint8)
    mask[first] = _window_mask(xp[first], yp[first], gate_y[first], gate_x[first], max_dx, pw[:, 0], pw[:, 1])
    ti, wi = _match(dt, dw, mask, config)
    if len(ti) < config.min_inliers:
        return failed(f"only {len(ti)} distinctive feature matches between the tele and the wide image (at least "
                      f"{config.min_inliers} needed): textureless images, or not a wide/tele pair of one scene",
                      len(ti))
    inl = _ransac_rows(du[ti], dv[ti], pw[wi, 1], s0, config)
    if inl.sum() < 3:
        return failed("no scale, roll and vertical offset inside the search ranges explains the matches",
                      len(ti))
    p, inl = _refine_rows(du[ti], dv[ti], pw[wi, 1], inl, config.inlier_px)

    # Second pass: re-match inside a narrow band around the first fit, where far fewer wrong candidates
    # compete in the ratio test; the fit is then redone on those matches.
    band_px = np.full(len(du), config.rematch_px)
    ti2, wi2 = _match(dt, dw, _window_mask(xp, p[0] * du + p[1] * dv + p[2], band_px, gate_x, max_dx, pw[:, 0],
                                           pw[:, 1]), config)
    if len(ti2) >= len(ti) * 0.5 and len(ti2) >= config.min_inliers:
        ti, wi = ti2, wi2
        inl = np.abs(pw[wi, 1] - (p[0] * du[ti] + p[1] * dv[ti] + p[2])) <= config.inlier_px
        if inl.sum() >= 3:
            p, inl = _refine_rows(du[ti], dv[ti], pw[wi, 1], inl, config.inlier_px)
    mu, mv, my_, mx_ = du[ti], dv[ti], pw[wi, 1], pw[wi, 0]
    kp_inl = inl
    S = np.array([[1 / kx, 0, 0.5 / kx - 0.5], [0, 1 / ky, 0.5 / ky - 0.5], [0, 0, 1.0]])  # keypoint image -> tele

    # Sub-pixel rows for the matches near the keypoint fit. The band is wider than the inlier threshold
    # so that a tele the similarity cannot express (keystone) still has its outer points in it.
    fu, fv, fy, thr = mu, mv, my_, config.inlier_px
    band = np.abs(my_ - (p[0] * mu + p[1] * mv + p[2])) <= config.model_band_px

    looked = {"tried": 0, "alike": 0}

    def refined(H_tele: np.ndarray, idx: np.ndarray):
        # patches come from the tele at about wide scale (its keypoint image), so they are not aliased
        y_ref, ok = _refine_subpixel(gw, small, H_tele @ S, pt[ti][idx], pw[wi][idx], config)
        looked.update(tried=len(idx), alike=int(ok.sum()))
        return (mu[idx][ok], mv[idx][ok], y_ref[ok]) if ok.sum() >= config.min_inliers else None

    sel = np.flatnonzero(band)
    if len(sel) > config.max_refined:  # an even spread over the tele's rows keeps scale and roll pinned
        sel = sel[np.argsort(mv[sel])][np.linspace(0, len(sel) - 1, config.max_refined).astype(int)]
    if len(sel) < config.min_inliers:
        return failed(f"only {len(sel)} matches lie near one rig (at least {config.min_inliers} needed): "
                      "textureless or repetitive images, or not a wide/tele pair of one scene", len(ti), len(sel))
    if config.refine:
        got = refined(_similarity_map(p, cx0, prior.tele_hw), sel)
        if got is not None:
            (fu, fv, fy), thr = got, config.refined_inlier_px
    start = np.abs(fy - (p[0] * fu + p[1] * fv + p[2])) <= max(thr, config.inlier_px)
    if start.sum() < 3:
        return failed("the matches' rows disagree once measured to a fraction of a pixel", len(ti), int(start.sum()))
    p, fin = _refine_rows(fu, fv, fy, start, thr)
    sim_rms = _rms((fy - (p[0] * fu + p[1] * fv + p[2]))[fin])

    # A homography with keystone only when the similarity leaves a large structured residual: the
    # homography fits the same points clearly better (an F test on their robust costs, since two more
    # parameters always fit a little better) and moves a tele corner's row by enough to matter to SGBM.
    model, q = "similarity", None
    k, kin = _fit_keystone(fu, fv, fy, p, thr)
    if kin.sum() >= config.min_inliers:
        k_rms = _rms((fy - _keystone_rows(k, fu, fv))[kin])
        cost_s = float(np.minimum((fy - (p[0] * fu + p[1] * fv + p[2])) ** 2, thr ** 2).sum())
        cost_k = float(np.minimum((fy - _keystone_rows(k, fu, fv)) ** 2, thr ** 2).sum())
        f_stat = (cost_s - cost_k) / 2 / max(cost_k / max(len(fy) - 5, 1), 1e-12)
        cu = np.array([-1.0, 1.0, 1.0, -1.0]) * (tw - 1) / 2
        cv = np.array([-1.0, -1.0, 1.0, 1.0]) * (th - 1) / 2
        corner_px = float(np.abs(_keystone_rows(k, cu, cv) - (p[0] * cu + p[1] * cv + p[2])).max())
        if f_stat >= config.keystone_min_f and corner_px >= config.keystone_min_px and k_rms < sim_rms:
            model, q = "homography", k
            if config.refine:  # the outer rows again, now measured through the keystone map
                got = refined(_keystone_map(k, cx0, prior.tele_hw), sel)
                if got is not None:
                    fu, fv, fy = got
                    q, kin = _fit_keystone(fu, fv, fy, k, thr)
    if q is None:
        rms, n_inl, inl_u, inl_v = sim_rms, int(fin.sum()), fu[fin], fv[fin]
    else:
        rms = _rms((fy - _keystone_rows(q, fu, fv))[kin])
        n_inl, inl_u, inl_v = int(kin.sum()), fu[kin], fv[kin]
    s = math.hypot(p[0], p[1])
    sigma = _row_sigmas(inl_u, inl_v, rms, prior.tele_hw, s)
    coverage = min(float(np.ptp(inl_u)) / tw, float(np.ptp(inl_v)) / th) if n_inl >= 2 else 0.0

    # The horizontal offset: the client's or the nominal one, unless points at infinity disprove it.
    x_source = "client" if (x_from_client or tele_x0_px is not None) else "nominal"
    cx = cx0 if tele_x0_px is None else float(tele_x0_px) - 0.5 + s * tw / 2.0
    shift = _infinity_shift_px(mx_[kp_inl] - (cx + p[1] * mu[kp_inl] - p[0] * mv[kp_inl]), config)
    if shift is not None:
        cx += shift
        x_source = "scene"
    H = _similarity_map(p, cx, prior.tele_hw) if q is None else _keystone_map(q, cx, prior.tele_hw)

    reasons = []
    if config.refine and thr != config.refined_inlier_px and looked["tried"]:
        reasons.append(f"only {looked['alike']} of {looked['tried']} matched points look alike up close (patch "
                       f"correlation at least {config.patch_min_ncc:g}; {config.min_inliers} needed): the tele "
                       "image does not seem to show this scene")
    if n_inl < config.min_inliers:
        reasons.append(f"only {n_inl} matches agree on one rig (at least {config.min_inliers} needed): "
                       "textureless or repetitive images, or not a wide/tele pair of one scene")
    if rms > config.max_residual_px:
        reasons.append(f"the best {model} leaves a vertical residual of {rms:.2f} px (limit "
                       f"{config.max_residual_px:g} px): the pair does not look rectified")
    if coverage < config.min_coverage:
        reasons.append(f"the matches that agree span only {100 * coverage:.0f} % of the tele image's width or "
                       f"height (at least {100 * config.min_coverage:.0f} % needed): the rig outside them is a guess")
    if sigma["edge_px"] > config.max_edge_sigma_px or sigma["scale"] > config.max_scale_sigma or \
            sigma["rotation_deg"] > config.max_rotation_sigma_deg:
        reasons.append(f"the matches do not pin the rig down (predicted error of the tele's top/bottom edges "
                       f"{sigma['edge_px']:.2f} px, of its scale {100 * sigma['scale']:.2f} %, of its roll "
                       f"{sigma['rotation_deg']:.3f} deg; limits {config.max_edge_sigma_px:g} px, "
                       f"{100 * config.max_scale_sigma:g} %, {config.max_rotation_sigma_deg:g} deg): too few of them, "
                       "or bunched in one part of the tele image")
    return RigEstimate(tuple(float(v) for v in H.ravel()), tuple(prior.wide_hw), tuple(prior.tele_hw), model,
                       x_source, int(len(ti)), n_inl, rms, sim_rms, sigma, not reasons, "; ".join(reasons),
                       (time.perf_counter() - t0) * 1000)


def require_reliable(estimate: RigEstimate) -> RigEstimate:
    """The estimate itself, or :class:`RigUnreliable` saying why it cannot be trusted and what to do."""
    if estimate.reliable:
        return estimate
    raise RigUnreliable(f"rig=auto could not locate the tele image in the wide image reliably: {estimate.reason}. "
                        "Pass the tele FOV explicitly with tele_rect=x0,y0,x1,y1 (wide pixels), or leave rig "
                        "unset to use the centred W/zoom x H/zoom rectangle")


def auto_rig(wide: np.ndarray, tele: np.ndarray, prior: TeleWideRig, tele_x0_px: float | None = None,
             config: RigEstimationConfig = RigEstimationConfig(),
             x_from_client: bool = False) -> tuple[TeleWideRig, np.ndarray, RigEstimate]:
    """``rig=auto``: estimate, refuse an unreliable estimate, and rectify the tele onto the estimated rig.

    Returns:
        (the axis-aligned rig, carrying the estimate; the rectified tele image of that rig's tele_hw;
         the estimate). Raises :class:`RigUnreliable` when the estimate fails a limit.
    """
    est = require_reliable(estimate_rig(wide, tele, prior, tele_x0_px, config, x_from_client))
    t0 = time.perf_counter()
    if map_distance_px(est.H, rig_tele_to_wide(prior), prior.tele_hw) <= config.keep_nominal_px:
        # Within a fraction of a pixel everywhere: resampling would only blur the tele.
        rig, rectified = prior, tele
    else:
        rig = rectified_rig(est.H, prior.wide_hw, prior.tele_hw)
        rectified = rectify_tele(tele, est.H, rig)
    est = replace(est, time_ms=est.time_ms + (time.perf_counter() - t0) * 1000)
    return rig.with_estimate(est), rectified, est


RIG_MODES = ("nominal", "auto")


@dataclass(frozen=True)
class ResolvedRig:
    """The rig a request runs with, and the tele image the matchers see.

    Attributes:
        rig: the axis-aligned rig (carrying its estimate when ``source`` is 'auto').
        tele: (h, w, C) the tele image of ``rig.tele_hw``: the input itself, or rectified onto the rig.
        source: 'centred' (the W/zoom x H/zoom default), 'rect' (the client's tele_rect) or 'auto'.
    """

    rig: TeleWideRig
    tele: np.ndarray
    source: str

    def to_dict(self) -> dict:
        """What the service reports about the rig (X-Tele-Rig, format=json, the demo page): the rectangle
        the answer was computed with and, for 'auto', the estimate behind it."""
        rig = self.rig
        est = rig.estimate
        out = {"source": self.source, "rect": list(rig.tele_rect), "tele_hw": list(rig.tele_hw),
               "zoom": round(rig.zoom, 5)}
        if est is None:
            H = rig_tele_to_wide(rig)
            out.update(rotation_deg=0.0, rect_px=[float(v) for v in rig.tele_rect],
                       corners_px=[[round(float(x), 2), round(float(y), 2)] for x, y in map_corners_px(H, rig.tele_hw)])
            return out
        d = est.to_dict()
        for k in ("wide_hw", "reliable", "reason"):
            d.pop(k)
        return {**out, **d}  # the estimate's zoom (unrounded rectangle) replaces the integer rig's


def resolve_rig(wide: np.ndarray, tele: np.ndarray, zoom: float = 2.0,
                tele_rect: tuple[int, int, int, int] | None = None, mode: str = "nominal",
                tele_x0_px: float | None = None, config: RigEstimationConfig = RigEstimationConfig()) -> ResolvedRig:
    """A request's rig from its images and options; the one place the service, the CLI and the
    benchmarks turn (zoom, tele_rect, rig, tele_x0) into a rig.

    ``mode`` 'nominal' is the rig as described (tele_rect, else the centred W/zoom rectangle); 'auto'
    estimates it (:func:`auto_rig`) around that nominal rig, whose horizontal centre it keeps unless
    ``tele_x0_px`` (a calibrated left edge) is given or the scene proves otherwise. Raises
    :class:`RigError` for a rig that does not fit the images and :class:`RigUnreliable` for an estimate
    that cannot be trusted.
    """
    if mode not in RIG_MODES:
        raise RigError(f"rig must be one of {', '.join(RIG_MODES)}, got {mode!r}")
    if tele_x0_px is not None and mode != "auto":
        raise RigError("tele_x0 sets the horizontal offset of an estimated rig: it needs rig=auto (with the "
                       "nominal rig, pass the whole rectangle as tele_rect)")
    prior = TeleWideRig.for_images(wide.shape[:2], tele.shape[:2], zoom, tele_rect)
    source = "rect" if tele_rect is not None else "centred"
    if mode == "nominal":
        return ResolvedRig(prior, tele, source)
    rig, rectified, _ = auto_rig(wide, tele, prior, tele_x0_px, config, x_from_client=tele_rect is not None)
    return ResolvedRig(rig, rectified, "auto")
