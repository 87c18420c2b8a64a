"""The ground plane: a street's road or a room's floor in the tele FOV's bottom rows."""

from __future__ import annotations

import numpy as np

from app.fusion.completion.config import PlaneConfig
from app.fusion.completion.plane_fit import _spread_subsample, fit_plane_robust
from app.geometry import TeleWideRig


def ground_plane(d: np.ndarray, valid: np.ndarray, rig: TeleWideRig, config: PlaneConfig,
                 seed: int = 1000) -> np.ndarray | None:
    """The robust plane (a, b, c) of the bottom ``config.ground_rows`` of the tele FOV's valid pixels, or
    None when it is off, has too few points, or is not a ground: its disparity must grow toward the
    bottom of the image (b > 0), else a wall or an object fills the bottom rows and the band planes are
    the better guess. ``seed``: RANSAC's (a fixed one, so one pair always gets the same plane;
    ``benchmarks/street_test_stability.py`` varies it)."""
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
    p = fit_plane_robust(xs, ys, vals, config.inlier_px, config.ransac_iters, seed=seed,
                         slope_x=config.ground_slope_x)
    if p is None or p[1] <= 0:
        return None
    return p
