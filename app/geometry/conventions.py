"""The paper's two ways of feeding a tele-wide pair to a stereo matcher.

* W convention (TW-SMNet(W), MT-TW-SMNet): the tele image is down-sampled by the zoom and zero-padded
  into its place in the wide frame, so the matcher sees a wide-sized right image.
* T convention (TW-SMNet(T), classical SGBM): the wide image's tele rectangle is up-sampled to the tele
  image's pixels, so matching happens at tele resolution; disparities are then divided by the tele
  pixels per wide pixel (the zoom when both sensors match) to get wide pixels.

Images are (H, W, C) or (H, W) numpy arrays; disparity maps are float32 (H, W) in the stated pixels with
NaN for invalid.
"""

from __future__ import annotations

import cv2
import numpy as np

from app.geometry.resample import resize_map
from app.geometry.errors import RigError
from app.geometry.rig import TeleWideRig


def place_in_wide_frame(tele: np.ndarray, wide_hw: tuple[int, int],
                        rect: tuple[int, int, int, int]) -> np.ndarray:
    """Resample ``tele`` onto ``rect`` (x0, y0, x1, y1, wide pixels) of a zero (H, W) = ``wide_hw`` frame."""
    x0, y0, x1, y1 = rect
    rh, rw = y1 - y0, x1 - x0
    interp = cv2.INTER_AREA if tele.shape[1] > rw else cv2.INTER_LINEAR
    small = cv2.resize(tele, (rw, rh), interpolation=interp)
    out = np.zeros(tuple(wide_hw) + tele.shape[2:], dtype=tele.dtype)
    out[y0:y1, x0:x1] = small.reshape(out[y0:y1, x0:x1].shape)
    return out


def tele_to_wide_frame(tele: np.ndarray, rig: TeleWideRig) -> np.ndarray:
    """W convention: the tele image resampled to wide pixels and zero-padded into the wide frame.

    Returns an array of the wide image's (H, W) with the tele's channels and dtype; zeros outside the
    tele rectangle.
    """
    if tele.shape[:2] != tuple(rig.tele_hw):
        raise RigError(f"tele image is {tele.shape[1]}x{tele.shape[0]}, the rig expects "
                       f"{rig.tele_hw[1]}x{rig.tele_hw[0]}")
    return place_in_wide_frame(tele, rig.wide_hw, rig.tele_rect)


def wide_crop_to_tele(wide: np.ndarray, rig: TeleWideRig) -> np.ndarray:
    """T convention: the wide image's tele rectangle up-sampled to the tele image's pixel count."""
    if wide.shape[:2] != tuple(rig.wide_hw):
        raise RigError(f"wide image is {wide.shape[1]}x{wide.shape[0]}, the rig expects "
                       f"{rig.wide_hw[1]}x{rig.wide_hw[0]}")
    th, tw = rig.tele_hw
    crop = wide[rig.slices]
    interp = cv2.INTER_CUBIC if rig.tele_px_per_wide_px > 1 else cv2.INTER_AREA
    return cv2.resize(crop, (tw, th), interpolation=interp)


def tele_disparity_to_wide(disp_tele_px: np.ndarray, rig: TeleWideRig) -> np.ndarray:
    """A T-convention disparity map (tele pixels, on the tele grid) as a wide-frame map in wide pixels.

    Values are divided by :attr:`TeleWideRig.tele_px_per_wide_px`; the map is resampled onto the tele
    rectangle with validity-weighted averaging, so NaN holes do not smear into valid pixels. Pixels
    outside the tele rectangle are NaN.
    """
    if disp_tele_px.shape != tuple(rig.tele_hw):
        raise RigError(f"tele disparity is {disp_tele_px.shape}, the rig expects {rig.tele_hw}")
    d = np.asarray(disp_tele_px, np.float32) / np.float32(rig.tele_px_per_wide_px)
    small = resize_map(d, rig.rect_hw)
    out = np.full(tuple(rig.wide_hw), np.nan, np.float32)
    out[rig.slices] = small
    return out
