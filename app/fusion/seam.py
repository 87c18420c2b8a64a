"""FGS post-processing of a decision-selected map (paper Sec. V-C): the Fast Global Smoother (Min et al.
2014), guided by the wide image, smooths the whole map, and only the strip around the tele FOV border is
replaced by the smoothed values, so the disparity step at the border fades while the centre keeps the
stereo estimate."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from app.errors import InvalidInput
from app.geometry import TeleWideRig


@dataclass(frozen=True)
class SeamConfig:
    """FGS seam smoothing.

    Attributes:
        lam: FGS smoothness weight (lambda); larger spreads values further.
        sigma_color: FGS colour range of the guide (0-255 scale); smaller keeps colour edges sharper.
        width_px: half-width of the replaced strip, wide pixels on each side of the tele border.
        lambda_attenuation: FGS per-iteration lambda attenuation (OpenCV default 0.25).
        num_iter: FGS iterations (OpenCV default 3).
    """

    lam: float = 200.0
    sigma_color: float = 10.0
    width_px: int = 12
    lambda_attenuation: float = 0.25
    num_iter: int = 3

    def __post_init__(self) -> None:
        if not (self.lam > 0 and self.sigma_color > 0 and self.width_px >= 1 and self.num_iter >= 1):
            raise InvalidInput(f"invalid seam config {self}")


def _check_inputs(wide: np.ndarray, disparity: np.ndarray, rig: TeleWideRig) -> None:
    if wide.shape[:2] != tuple(rig.wide_hw) or wide.dtype != np.uint8:
        raise InvalidInput(f"wide image must be uint8 {tuple(rig.wide_hw)}x3, got {wide.dtype} {wide.shape}")
    if disparity.shape != tuple(rig.wide_hw):
        raise InvalidInput(f"disparity is {disparity.shape}, the rig's wide image is {tuple(rig.wide_hw)}")


def fgs_normalised(wide: np.ndarray, values: np.ndarray, weight: np.ndarray, lam: float, sigma_color: float,
                   lambda_attenuation: float = 0.25, num_iter: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Weighted FGS: ``FGS(v * w) / FGS(w)``, guided by ``wide``.

    Dividing by the filtered weight makes pixels with weight 0 (holes, low confidence) take values from
    their well-supported neighbours instead of pulling the result towards 0.

    Args:
        wide: (H, W, 3) uint8 RGB guide.
        values: (H, W) float; entries with weight 0 are ignored (may be NaN).
        weight: (H, W) float >= 0.
    Returns:
        (values float32 (H, W), NaN where no weight reached the pixel;
         support float32 (H, W), the filtered weight ``FGS(w)``).
    """
    w = np.asarray(weight, np.float32)
    v = np.where(w > 0, np.nan_to_num(np.asarray(values, np.float32)), 0).astype(np.float32)
    guide = np.ascontiguousarray(wide)
    num = cv2.ximgproc.fastGlobalSmootherFilter(guide, v * w, lam, sigma_color, lambda_attenuation, num_iter)
    den = cv2.ximgproc.fastGlobalSmootherFilter(guide, w, lam, sigma_color, lambda_attenuation, num_iter)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 1e-4, num / den, np.nan).astype(np.float32), den.astype(np.float32)


def smooth_seam(wide: np.ndarray, disparity: np.ndarray, rig: TeleWideRig,
                config: SeamConfig = SeamConfig()) -> np.ndarray:
    """Replace the strip around the tele border with the FGS-smoothed map.

    Args:
        wide: (H, W, 3) uint8 RGB wide image (the guide).
        disparity: (H, W) float merged disparity, wide pixels, NaN = invalid.
        rig: (H, W) = rig.wide_hw; the strip is ``rig.seam_mask(config.width_px)``.
    Returns:
        float32 (H, W): equal to ``disparity`` outside the strip and wherever it was NaN (invalid pixels
        stay invalid); the smoothed value elsewhere in the strip.
    """
    d = np.asarray(disparity, np.float32)
    _check_inputs(wide, d, rig)
    valid = np.isfinite(d)
    smoothed, _ = fgs_normalised(wide, d, valid.astype(np.float32), config.lam, config.sigma_color,
                              config.lambda_attenuation, config.num_iter)
    replace = rig.seam_mask(config.width_px) & valid & np.isfinite(smoothed)
    return np.where(replace, smoothed, d).astype(np.float32)
