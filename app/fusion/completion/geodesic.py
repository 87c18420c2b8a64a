"""The geodesic fill: the nearest centre value along image paths that are expensive across colour edges, so
objects cut by the tele border continue outward until their edge."""

from __future__ import annotations

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from app.fusion.completion.config import GeodesicConfig
from app.fusion.completion.maps import _apply_fallback, _check_centre, _check_wide, _keep_centre
from app.geometry import TeleWideRig
from app.geometry.resample import resize_map


NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def _geodesic_graph(guide: np.ndarray, target: np.ndarray, sigma_color: float) -> sp.csr_matrix:
    """Directed 8-neighbour graph whose edges enter only ``target`` pixels (so the search never wanders
    through the valid centre); an edge costs step length * (1 + colour difference / sigma_color).

    Built directly in CSR form: node p's row lists its neighbours in the fixed order of ``NEIGHBOURS``, so
    no COO sort is needed (the graph build dominated the fill's time otherwise).
    """
    h, w = target.shape
    idx = np.arange(h * w, dtype=np.int32).reshape(h, w)
    nbr = np.full((h, w, len(NEIGHBOURS)), -1, np.int32)
    cost = np.zeros((h, w, len(NEIGHBOURS)), np.float32)
    steps: dict[tuple[int, int], np.ndarray] = {}
    for k, (dy, dx) in enumerate(NEIGHBOURS):
        src = (slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx)))
        dst = (slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx)))
        # the opposite neighbour's steps are these pixel pairs the other way round: the same costs, in the
        # same order (its sources are these destinations), so each pair's colour difference is taken once
        step = steps.get((-dy, -dx))
        if step is None:
            diff = np.sqrt(np.square(guide[src] - guide[dst]).sum(axis=-1))
            step = steps[(dy, dx)] = float(np.hypot(dy, dx)) * (1.0 + diff / sigma_color)
        nbr[src + (k,)] = np.where(target[dst], idx[dst], -1)
        cost[src + (k,)] = step
    keep = nbr >= 0
    indptr = np.zeros(h * w + 1, np.int32)
    np.cumsum(keep.sum(axis=2, dtype=np.int32).ravel(), out=indptr[1:])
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
    # the cost of a step is in working pixels; the cut-off is given in wide pixels
    limit = config.cutoff_px * config.scale
    box = _reach_box(seeds, limit)
    bh, bw = box[0].stop - box[0].start, box[1].stop - box[1].start
    graph = _geodesic_graph(guide[box], ~seeds[box], config.sigma_color * config.scale)
    dist, _, source = dijkstra(graph, directed=True, indices=np.flatnonzero(seeds[box]), min_only=True,
                               return_predecessors=True, limit=limit)
    reached = source >= 0
    source = np.where(reached, source, 0)
    val = np.full((sh, sw), np.nan, np.float32)
    conf = np.zeros((sh, sw), np.float32)
    far = np.full((sh, sw), np.inf, np.float32)
    val[box] = np.where(reached, d_s[box].ravel()[source], np.nan).reshape(bh, bw)
    conf[box] = np.where(reached, c_s[box].ravel()[source], 0).reshape(bh, bw)
    far[box] = np.where(reached, dist / config.scale, np.inf).reshape(bh, bw)
    up = [cv2.resize(a, (w, h), interpolation=cv2.INTER_NEAREST) for a in (val, conf, far)]
    return up[0], up[1], up[2]


def _reach_box(seeds: np.ndarray, limit: float) -> tuple[slice, slice]:
    """The seeds' bounding box grown by the cut-off (the whole grid without seeds): no path within the
    cut-off leaves it, since a step costs at least its length. Searching it alone gives every result the
    whole grid gives, in the same order (its row-major node numbering keeps the grid's)."""
    rows, cols = np.flatnonzero(seeds.any(axis=1)), np.flatnonzero(seeds.any(axis=0))
    if rows.size == 0:
        return slice(0, seeds.shape[0]), slice(0, seeds.shape[1])
    m = int(np.ceil(limit)) + 1
    return (slice(max(0, rows[0] - m), min(seeds.shape[0], rows[-1] + 1 + m)),
            slice(max(0, cols[0] - m), min(seeds.shape[1], cols[-1] + 1 + m)))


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
