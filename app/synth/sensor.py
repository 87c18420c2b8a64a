"""The two cameras' photometric differences: exposure, white balance, optics blur and sensor noise.

Real tele-wide pairs differ in all of these (different lenses, sensors and ISPs), so a matcher trained
on synthetic pairs must not rely on identical intensities.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class SensorModel:
    """Maps a rendered float image to what a camera delivers.

    Attributes:
        exposure: global gain.
        white_balance: (3,) per-channel gains.
        blur_sigma_px: Gaussian optics blur in this camera's pixels (0: none).
        read_noise: std of additive noise in [0, 1] units.
        shot_noise: std of signal-dependent noise, times sqrt(intensity).
    """

    exposure: float = 1.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    blur_sigma_px: float = 0.0
    read_noise: float = 0.0
    shot_noise: float = 0.0

    def apply(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(H, W, 3) float32 RGB about [0, 1] -> (H, W, 3) uint8 RGB."""
        out = img * (np.float32(self.exposure) * np.asarray(self.white_balance, np.float32))
        if self.blur_sigma_px > 0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur_sigma_px)
        if self.read_noise > 0 or self.shot_noise > 0:
            sigma = np.float32(self.read_noise) + np.float32(self.shot_noise) * np.sqrt(np.clip(out, 0, None))
            out = out + sigma * rng.standard_normal(out.shape, dtype=np.float32)
        return np.clip(out * 255.0 + 0.5, 0, 255).astype(np.uint8)


IDEAL = SensorModel()


def random_sensors(rng: np.random.Generator) -> tuple[SensorModel, SensorModel]:
    """(wide, tele) sensor models. The wide camera only gets a little anti-aliasing blur and noise;
    the tele differs in exposure (+-25 %), white balance (+-8 % per channel), blur and noise."""
    wide = SensorModel(1.0, (1.0, 1.0, 1.0), float(rng.uniform(0.35, 0.6)),
                       float(rng.uniform(0.5, 2.0) / 255), float(rng.uniform(0.0, 0.01)))
    tele = SensorModel(float(rng.uniform(0.75, 1.25)), tuple(float(g) for g in rng.uniform(0.92, 1.08, 3)),
                       float(rng.uniform(0.4, 1.0)), float(rng.uniform(0.5, 3.0) / 255),
                       float(rng.uniform(0.0, 0.015)))
    return wide, tele
