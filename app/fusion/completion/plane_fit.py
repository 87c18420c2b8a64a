"""The robust plane fit that the band planes and the ground plane share."""

from __future__ import annotations

import numpy as np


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


def _spread_subsample(n: int, k: int) -> np.ndarray:
    """``k`` indices spread evenly over ``range(n)`` (all of them when ``n <= k``): deterministic."""
    return np.arange(n) if n <= k else np.linspace(0, n - 1, k).astype(int)
