"""The tele-wide training/evaluation sample, shared by the synthetic generator and the dataset readers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.geometry import TeleWideRig


@dataclass
class TeleWideSample:
    """A wide image, a tele image and the wide view's ground truth.

    Attributes:
        wide: (H, W, 3) uint8 RGB, the left (wide) camera.
        tele: (h, w, 3) uint8 RGB, the right (tele) camera at its own resolution; (h, w) = rig.tele_hw.
        disparity: (H, W) float32 wide-view disparity in wide pixels (d = f B / z), NaN invalid.
        occlusion: (H, W) bool, True where the wide pixel's point is hidden from the right camera by
            nearer geometry (independent of the tele FOV; all False when unknown).
        rig: where the tele FOV lies in the wide image.
        name: e.g. ``"street-123"`` or ``"kitti2015-000042"``.
        meta: optional facts such as ``focal_px`` and ``baseline_m`` (for depth in metres),
            ``tele_dy_px`` (vertical misalignment of the tele) and ``family``.
    """

    wide: np.ndarray
    tele: np.ndarray
    disparity: np.ndarray
    occlusion: np.ndarray
    rig: TeleWideRig
    name: str
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        H, W = self.rig.wide_hw
        checks = (
            (self.wide.shape == (H, W, 3) and self.wide.dtype == np.uint8, f"wide must be ({H}, {W}, 3) uint8, got {self.wide.dtype} {self.wide.shape}"),
            (self.tele.shape == tuple(self.rig.tele_hw) + (3,) and self.tele.dtype == np.uint8,
             f"tele must be {tuple(self.rig.tele_hw) + (3,)} uint8, got {self.tele.dtype} {self.tele.shape}"),
            (self.disparity.shape == (H, W) and self.disparity.dtype == np.float32,
             f"disparity must be ({H}, {W}) float32, got {self.disparity.dtype} {self.disparity.shape}"),
            (self.occlusion.shape == (H, W) and self.occlusion.dtype == bool, f"occlusion must be ({H}, {W}) bool, got {self.occlusion.dtype} {self.occlusion.shape}"),
        )
        for ok, msg in checks:
            if not ok:
                raise ValueError(f"{self.name}: {msg}")

    @property
    def valid(self) -> np.ndarray:
        """(H, W) bool, True where the GT disparity is known."""
        return np.isfinite(self.disparity)
