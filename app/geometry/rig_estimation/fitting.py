"""Model fitting: the rows of the matches explain scale, roll and vertical offset (a similarity, by RANSAC
and least squares) or a keystone homography; the horizontal offset at infinity from the far scene."""

from __future__ import annotations

import math

import numpy as np

from app.geometry.homography import similarity_tele_to_wide, tele_centre_px
from app.geometry.rig_estimation.config import RigEstimationConfig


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
    (``cx``, cy); its x row follows its y row as a small rotation's does (:mod:`app.geometry.rig_estimation`)."""
    a, b, cy, g, h = (float(v) for v in q)
    uc, vc = tele_centre_px(tele_hw)
    H = (np.array([[1.0, 0, cx], [0, 1.0, cy], [0, 0, 1.0]]) @ np.array([[b, -a, 0.0], [a, b, 0.0], [g, h, 1.0]])
         @ np.array([[1.0, 0, -uc], [0, 1.0, -vc], [0, 0, 1.0]]))
    return H / H[2, 2]


def _rms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(r ** 2))) if r.size else math.inf
