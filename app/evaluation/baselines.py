"""The classical baselines of the evaluation tables, next to the fusion modes.

* ``sgbm+rowfill``: SGBM at tele resolution (T convention) inside the tele FOV only, and per-row nearest
  fill of the rest: the naive answer every method is compared with, kept as it was first measured (the
  pipeline's SGBM also matches the band right of the FOV).
* ``sgbm-w``: SGBM on the wide image against the zero-padded tele (the W convention); it has no
  estimate outside the tele FOV, so its surround is all wrong by construction.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from app.fusion.classical_stereo import SgbmConfig, classical_stereo, normalise_pair, sgbm_tele
from app.fusion.completion import row_fill
from app.geometry import TeleWideRig, tele_to_wide_frame


def sgbm_row_fill(wide: np.ndarray, tele: np.ndarray, rig: TeleWideRig,
                  config: SgbmConfig = SgbmConfig()) -> np.ndarray:
    centre, conf = classical_stereo(wide, tele, rig, replace(config, match_right_band=False))
    filled, _ = row_fill(centre, rig, conf)
    return filled


def sgbm_zero_padded(wide: np.ndarray, tele: np.ndarray, rig: TeleWideRig,
                     config: SgbmConfig = SgbmConfig()) -> np.ndarray:
    right = tele_to_wide_frame(tele, rig)
    left, right = normalise_pair(wide, right, config.photometric)
    ndisp = int(np.ceil(config.max_disparity_wide_px / 16.0) * 16)
    disp, _ = sgbm_tele(left, right, ndisp, config)
    return np.where(rig.tele_mask(), disp, np.nan).astype(np.float32)


BASELINES = {"sgbm+rowfill": sgbm_row_fill, "sgbm-w": sgbm_zero_padded}
