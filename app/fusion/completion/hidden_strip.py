"""The hidden strip: the street sides continued into the tele FOV, over each row's pixels left of its
first match, which the tele image does not see (``StreetConfig.hidden_strip``)."""

from __future__ import annotations

import numpy as np

from app.fusion.completion.config import PlaneConfig, StreetConfig
from app.fusion.completion.maps import _check_centre
from app.fusion.completion.street import _street
from app.geometry import TeleWideRig


def _hidden_strip(sides: np.ndarray | None, rig: TeleWideRig, config: StreetConfig) -> np.ndarray | None:
    """The street sides inside the tele FOV (the strip left of each row's first match), or None."""
    if sides is None or not config.hidden_strip:
        return None
    return np.where(rig.tele_mask(), sides, np.nan).astype(np.float32)


def street_strip(centre: np.ndarray, confidence: np.ndarray | None, rig: TeleWideRig,
                 config: PlaneConfig = PlaneConfig(),
                 parts: tuple[np.ndarray | None, np.ndarray | None] | None = None) -> np.ndarray | None:
    """The street sides' values (:func:`street_sides`) over each tele FOV row's pixels left of its first
    match, the strip the tele image does not see (``StreetConfig.hidden_strip``); NaN elsewhere. None when
    street sides or the strip are off or the scene is no street. ``parts``: this centre's
    :func:`~app.fusion.completion.street.street_parts` for ``config``, when the caller has them."""
    if not (config.street.enabled and config.street.hidden_strip):
        return None
    if parts is None:
        d, c = _check_centre(centre, confidence, rig)
        parts = _street(d, c, rig, config)
    return _hidden_strip(parts[1], rig, config.street)
