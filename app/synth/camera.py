"""Pinhole cameras of a rectified tele-wide rig, derived exactly from a :class:`TeleWideRig`.

Frames: every camera looks along +z with x to the right and y down (the rig's rectified frame); the
wide (left) camera sits at the origin and the tele (right) camera at (B, 0, 0). Pixel centres are at
integer coordinates, so the centre of a W-pixel row is at (W - 1) / 2.

The tele camera is defined so that its image covers exactly ``rig.tele_rect``: tele pixel ``xt`` sees
what a point at infinity would show at wide coordinate ``x0 + (xt + 0.5) / s - 0.5`` with
``s = tele_w / rect_w`` (the pixel-centre convention of ``cv2.resize``). Its focal length is therefore
``f * s`` (``zoom * f`` when the rect is exactly W / zoom wide) and an off-centre rect only moves its
principal point. A point at depth z then lands in the W-convention tele image (the tele resized to
the rect, see :func:`app.geometry.tele_to_wide_frame`) exactly ``f * B / z`` wide pixels left of its
wide position: the GT disparity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.geometry import TeleWideRig


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics in pixels, centre in metres (rig frame), image size (H, W) in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    centre: tuple[float, float, float]
    hw: tuple[int, int]

    def projection(self) -> np.ndarray:
        """(3, 4) float64 ``K [I | -C]``: homogeneous world point to homogeneous pixel."""
        K = np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
        return K @ np.hstack([np.eye(3), -np.asarray(self.centre, float)[:, None]])

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points in metres (in front of the camera) to (N, 2) pixel coordinates."""
        p = np.asarray(points, float) - np.asarray(self.centre, float)
        return np.stack([self.cx + self.fx * p[:, 0] / p[:, 2], self.cy + self.fy * p[:, 1] / p[:, 2]], 1)

    def ray_directions(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(N, 3) float32 unit ray directions through pixel coordinates ``x``, ``y`` (N,)."""
        d = np.stack([(x - self.cx) / self.fx, (y - self.cy) / self.fy, np.ones_like(x, dtype=float)], 1)
        return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


@dataclass(frozen=True)
class RigCameras:
    """The three cameras a synthetic sample is rendered with.

    ``right`` is a wide-intrinsics camera at the tele camera's centre, padded by ``pad_px`` columns on
    the left so that every wide pixel's match ``x - d`` falls inside it; it only serves to decide which
    wide pixels the right camera cannot see (occlusion), independent of the tele's narrower FOV.
    """

    wide: PinholeCamera
    tele: PinholeCamera
    right: PinholeCamera
    pad_px: int


def rig_cameras(rig: TeleWideRig, focal_px: float, baseline_m: float, tele_dy_px: float = 0.0,
                pad_px: int = 0) -> RigCameras:
    """Cameras for ``rig`` with wide focal ``focal_px`` (wide pixels) and baseline ``baseline_m``.

    ``tele_dy_px`` shifts the tele principal point down by that many tele pixels: a small vertical
    misalignment of an imperfectly rectified pair (the GT stays horizontal disparity).
    """
    if not (focal_px > 0 and baseline_m > 0):
        raise ValueError(f"focal_px and baseline_m must be positive, got {focal_px}, {baseline_m}")
    H, W = rig.wide_hw
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    wide = PinholeCamera(focal_px, focal_px, cx, cy, (0.0, 0.0, 0.0), (H, W))
    x0, y0, x1, y1 = rig.tele_rect
    th, tw = rig.tele_hw
    sx, sy = tw / (x1 - x0), th / (y1 - y0)
    tele = PinholeCamera(focal_px * sx, focal_px * sy, (cx + 0.5 - x0) * sx - 0.5,
                         (cy + 0.5 - y0) * sy - 0.5 + tele_dy_px, (baseline_m, 0.0, 0.0), (th, tw))
    right = PinholeCamera(focal_px, focal_px, cx + pad_px, cy, (baseline_m, 0.0, 0.0), (H, W + pad_px))
    return RigCameras(wide, tele, right, int(pad_px))
