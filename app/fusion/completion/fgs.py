"""The FGS fill: confidence-weighted Fast Global Smoother propagation, ``FGS(d * c) / FGS(c)``."""

from __future__ import annotations

import numpy as np

from app.fusion.completion.config import FgsFillConfig
from app.fusion.completion.maps import _apply_fallback, _check_centre, _check_wide, _keep_centre
from app.fusion.seam import fgs_normalised
from app.geometry import TeleWideRig


def fgs_fill(wide: np.ndarray, centre: np.ndarray, rig: TeleWideRig, confidence: np.ndarray | None = None,
             config: FgsFillConfig = FgsFillConfig(), fallback: np.ndarray | None = None,
             fallback_confidence: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Fill pixels without a centre value by confidence-weighted FGS: ``FGS(d * c) / FGS(c)``.

    Where the propagated confidence ``FGS(c)`` is below ``config.min_support``, ``fallback`` is used (or
    NaN if none). Shapes as in :func:`geodesic_fill`; the filled confidence is ``FGS(c)`` clipped to [0, 1].
    """
    _check_wide(wide, rig)
    d, c = _check_centre(centre, confidence, rig)
    val, support = fgs_normalised(wide, d, c, config.lam, config.sigma_color)
    val = np.where(support >= config.min_support, val, np.nan)
    val, conf = _apply_fallback(val, np.clip(support, 0, 1), fallback, fallback_confidence)
    return _keep_centre(d, c, val, conf)
