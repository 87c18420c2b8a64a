"""A request's rig: as described (``rig=nominal``), or estimated, verified and the tele rectified onto it
(``rig=auto``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from app.geometry.errors import RigError
from app.geometry.homography import map_corners_px, map_distance_px
from app.geometry.rig import TeleWideRig
from app.geometry.rig_estimate import RigEstimate
from app.geometry.rig_estimation.config import RigEstimationConfig
from app.geometry.rig_estimation.estimate import estimate_rig
from app.geometry.rig_estimation.verification import require_reliable
from app.geometry.tele_mapping import rectified_rig, rectify_tele, rig_tele_to_wide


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
                tele_x0_px: float | None = None, config: RigEstimationConfig = RigEstimationConfig(),
                tele_hw: tuple[int, int] | None = None) -> ResolvedRig:
    """A request's rig from its images and options; the one place the service, the CLI and the
    benchmarks turn (zoom, tele_rect, rig, tele_x0) into a rig. ``tele_hw``: the tele's own size when
    ``tele`` is a reduced decode of it (mode 'nominal' only, whose rig the sizes alone decide).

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
    prior = TeleWideRig.for_images(wide.shape[:2], tele_hw or tele.shape[:2], zoom, tele_rect)
    source = "rect" if tele_rect is not None else "centred"
    if mode == "nominal":
        return ResolvedRig(prior, tele, source)
    rig, rectified, _ = auto_rig(wide, tele, prior, tele_x0_px, config, x_from_client=tele_rect is not None)
    return ResolvedRig(rig, rectified, "auto")
