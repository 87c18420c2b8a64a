"""Background planes: one robust plane per horizontal band of the tele FOV's rows, extended outward, with
the ground plane below the FOV and, in a street, the street sides beside it."""

from __future__ import annotations

import numpy as np

from app.fusion.completion.config import PlaneConfig
from app.fusion.completion.maps import _check_centre
from app.fusion.completion.plane_fit import _spread_subsample, fit_plane_robust
from app.fusion.completion.street import _bottom_profile, _street
from app.geometry import TeleWideRig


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
