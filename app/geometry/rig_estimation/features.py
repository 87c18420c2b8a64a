"""Features: keypoints of each image, their matches inside a window the rig allows, and the matched rows
measured to a tenth of a pixel by correlating small patches (:func:`_refine_subpixel`)."""

from __future__ import annotations

import cv2
import numpy as np

from app.geometry.homography import apply_map
from app.geometry.rig_estimation.config import RigEstimationConfig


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
