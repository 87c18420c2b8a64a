"""The entry point the pipeline calls: the centre kept, the rest filled by the method a
:class:`~app.fusion.completion.config.CompletionConfig` names, then the FOV's holes closed."""

from __future__ import annotations

import numpy as np

from app.fusion.completion.band_planes import _background_planes
from app.fusion.completion.config import CompletionConfig
from app.fusion.completion.fgs import fgs_fill
from app.fusion.completion.geodesic import geodesic_fill
from app.fusion.completion.hidden_strip import _hidden_strip
from app.fusion.completion.hole_selector import HoleSelector, shipped_selector
from app.fusion.completion.holes import close_by_column, fill_centre_holes
from app.fusion.completion.maps import _check_centre, _check_wide, _keep_centre
from app.fusion.completion.rows import row_fill
from app.fusion.completion.segments import segment_planes
from app.fusion.completion.street import _street
from app.geometry import TeleWideRig


def complete_surround(wide: np.ndarray, centre: np.ndarray, confidence: np.ndarray | None, rig: TeleWideRig,
                      config: CompletionConfig = CompletionConfig(),
                      street: tuple[np.ndarray | None, np.ndarray | None] | None = None,
                      closed: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A dense full-FOV disparity map from a centre estimate, with the method of ``config``.

    Valid centre pixels keep their value and confidence; every other pixel (the surround and the centre's
    holes) is filled by the method, fitted and seeded on the measured pixels only; then, when
    ``config.centre_holes`` is not 'method', the holes inside the tele FOV are replaced by :func:`fill_centre_holes`.

    Args:
        wide: (H, W, 3) uint8 RGB wide image, (H, W) = rig.wide_hw.
        centre: (H, W) float disparity, wide px, NaN = no estimate (e.g. :func:`classical_stereo`'s output).
        confidence: (H, W) in [0, 1] or None (1 wherever ``centre`` is finite).
        street, closed: what this function computes first, when the caller has it already for this centre
            and ``config`` (the pipeline's decision modes need both too): the centre's
            :func:`~app.fusion.completion.street.street_parts` for ``config.planes``, and its
            :func:`fill_centre_holes` with ``config``'s hole settings and street strip.
    Returns:
        (disparity float32 (H, W), finite everywhere when the centre has enough valid pixels -- all NaN when
         it has none; confidence float32 (H, W) in [0, 1]).
    """
    _check_wide(wide, rig)
    d, c = _check_centre(centre, confidence, rig)
    street = _street(d, c, rig, config.planes) if street is None else street
    out, conf = _complete_with_method(wide, d, c, rig, config, street)
    if config.segments.enabled and street[1] is None:
        # a street's sides are surfaces along the road that the image's regions cut across: on KITTI the
        # segment planes lost to them; elsewhere they replace the method's ramp where a region is measured
        planes = segment_planes(wide, d, c, rig, config.segments)
        out = np.where(np.isfinite(planes), planes, out)
    if config.centre_holes != "method":
        # after the method, which fits its planes and seeds its fill on measured values only
        closed, closed_conf = closed or close_centre_holes(wide, d, c, rig, config, street, shipped_selector())[:2]
        use = ~np.isfinite(d) & np.isfinite(closed)
        out, conf = np.where(use, closed, out), np.where(use, closed_conf, conf)
    return out.astype(np.float32), conf.astype(np.float32)


def close_centre_holes(wide: np.ndarray, d: np.ndarray, c: np.ndarray, rig: TeleWideRig, config: CompletionConfig,
                       street: tuple[np.ndarray | None, np.ndarray | None], selector: HoleSelector | None = None,
                       rows: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
    """The FOV's holes of a checked centre closed as ``config.centre_holes`` asks (:func:`fill_centre_holes`):
    'background_column' bounds a street's holes by their column (:func:`close_by_column`); 'learned' lets
    ``selector`` choose each such hole's neighbour in a street (:meth:`HoleSelector.close`; without one, the
    column bounds them). Both start from the rows' closing ('background'), which ``rows`` gives when the
    caller has it already. Returns (disparity, confidence, whether the selector ran)."""
    in_street = street[1] is not None
    stacked = config.centre_holes in ("background_column", "learned")
    if rows is None or not stacked:
        rows = fill_centre_holes(d, c, rig, config.decay_px, background=stacked or config.centre_holes == "background",
                                 strip=_hidden_strip(street[1], rig, config.planes.street))
    if not (in_street and stacked):
        return (*rows, False)
    if config.centre_holes == "learned" and selector is not None:
        # the selector replaces every hole the column would bound, so it starts from the rows alone
        return (*selector.close(wide, d, c, rig, *rows, config.decay_px), True)
    return (*close_by_column(d, c, rig, *rows, config.decay_px), False)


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
