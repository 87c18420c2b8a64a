"""Street sides: the tele FOV's rows continued left and right of it along the road and the street's walls
(:class:`~app.fusion.completion.config.StreetConfig`)."""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from app.fusion.completion.config import PlaneConfig, StreetConfig
from app.fusion.completion.ground import ground_plane
from app.fusion.completion.maps import _check_centre
from app.fusion.scale import measured_scale
from app.geometry import TeleWideRig


def centre_ground(d: np.ndarray, c: np.ndarray, rig: TeleWideRig, config: PlaneConfig,
                  seed: int = 1000) -> np.ndarray | None:
    """:func:`ground_plane` of a centre estimate's confident matches inside the tele FOV (``seed``:
    RANSAC's; the pipeline's is fixed)."""
    return ground_plane(d, np.isfinite(d) & (c > 0) & rig.tele_mask(), rig, config, seed)


def _street(d: np.ndarray, c: np.ndarray, rig: TeleWideRig,
            config: PlaneConfig) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The ground plane of the tele FOV's bottom rows (:func:`ground_plane`, or None) and, when street sides
    are on and the scene is a street (:func:`is_street`), the street sides (:func:`street_sides`; else
    None). Computed once per completion: the planes and the FOV's hidden strip both use them."""
    ground = centre_ground(d, c, rig, config)
    if ground is None or not (config.street.enabled and _street_test(d, c, ground, rig, config.street)):
        return ground, None
    # the edge values may come from SGBM's band too: they are read per row, not fitted
    return ground, street_sides(d, np.isfinite(d) & (c > 0), ground, rig, config.street)


def street_parts(centre: np.ndarray, confidence: np.ndarray | None, rig: TeleWideRig,
                 config: PlaneConfig = PlaneConfig()) -> tuple[np.ndarray | None, np.ndarray | None]:
    """:func:`_street` of a centre estimate: (the ground plane or None, the street sides or None), which the
    completion, its hidden strip and the street test all read; a caller that needs several of them (the
    pipeline) computes them once and passes them on."""
    d, c = _check_centre(centre, confidence, rig)
    return _street(d, c, rig, config)


def street_scene(centre: np.ndarray, confidence: np.ndarray | None, rig: TeleWideRig,
                 config: PlaneConfig = PlaneConfig()) -> bool:
    """Whether a centre estimate shows a street: the tele FOV's bottom rows hold a ground plane
    (:func:`ground_plane`) whose horizon lies where :class:`StreetConfig` expects a street's
    (:func:`is_street`). Rooms and close-ups do not pass: on the real split no Middlebury room does, and 113
    of the 124 KITTI train frames (28 of the 31 val frames) do."""
    d, c = _check_centre(centre, confidence, rig)
    ground = centre_ground(d, c, rig, config)
    return ground is not None and _street_test(d, c, ground, rig, config.street)


def _street_test(d: np.ndarray, c: np.ndarray, ground: np.ndarray, rig: TeleWideRig, config: StreetConfig) -> bool:
    """A street: the ground's horizon where a street's is (:func:`is_street`), measured at a scale where a row's
    edge value can be continued (``config.min_scale_px``): the sides extrapolate it linearly over hundreds of
    pixels, and at a median of a few pixels SGBM's sub-pixel noise is a large share of it."""
    if not is_street(ground, rig, config):
        return False
    if config.min_scale_px <= 0:
        return True
    scale = measured_scale(d, c, rig)
    return scale is not None and scale >= config.min_scale_px


def _vanishing_column(rig: TeleWideRig) -> float:
    x0, _, x1, _ = rig.tele_rect
    return (x0 + x1 - 1) / 2.0


def horizon_fraction(ground: np.ndarray, rig: TeleWideRig) -> float:
    """The horizon of a ground plane (a, b, c): the row where it reaches zero disparity at the vanishing
    column, as a fraction of the image height (negative: above the image)."""
    a, b, c = ground
    return float(-(a * _vanishing_column(rig) + c) / b / rig.wide_hw[0])  # ground_plane returns b > 0 only


def is_street(ground: np.ndarray, rig: TeleWideRig, config: StreetConfig) -> bool:
    """Whether a ground plane has its horizon (:func:`horizon_fraction`) inside ``config.horizon``: a camera
    looking along a ground that reaches far away."""
    return config.horizon[0] <= horizon_fraction(ground, rig) <= config.horizon[1]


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
        value[ok] = _row_nanmedian(values[ok])
        column[ok] = _row_nanmedian(columns[ok])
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
    out[some] = _row_nanmedian(windows[some])
    return out


def _row_nanmedian(table: np.ndarray) -> np.ndarray:
    """``np.nanmedian(table, axis=1)`` of a float table whose every row holds a finite value, by one sort
    (NaN sorts last): numpy's nanmedian of short rows goes through masked arrays, 5 ms of a street request."""
    ordered = np.sort(table, axis=1)
    n = np.isfinite(table).sum(axis=1)
    rows = np.arange(len(table))
    return (ordered[rows, (n - 1) // 2] + ordered[rows, n // 2]) / 2
