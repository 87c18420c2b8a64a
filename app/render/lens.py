"""Thin-lens defocus of a synthetic aperture: the circle of confusion in pixels from disparity, and the
disc kernel that spreads a point over it.

Why disparity is enough: a thin lens of focal length f and aperture diameter A, focused at depth z_f,
images a point at depth z as a blur circle of diameter ``c = A f |z - z_f| / (z (z_f - f))`` on the
sensor. For z_f >> f this is ``c ~= A f |1/z - 1/z_f|``; in pixels (f in pixels) and with the stereo
disparity ``d = f B / z`` of a baseline B it becomes ``c_px = (A / B) |d - d_f|``. The blur radius is
therefore linear in the disparity difference, with the dimensionless slope ``A / (2 B)``.
"""

from __future__ import annotations

from functools import lru_cache
import math

import numpy as np

# Sub-pixel samples per axis when measuring how much of a pixel the disc covers; 8 x 8 keeps the kernel
# rotation-invariant to about 1 % without a measurable cost (kernels are cached).
_DISC_SUPERSAMPLE = 8


def strength_from_aperture(aperture_diameter_m: float, baseline_m: float) -> float:
    """The blur slope of a virtual lens: pixels of blur radius per pixel of disparity difference.

    Args:
        aperture_diameter_m: diameter of the simulated lens aperture in metres (> 0).
        baseline_m: stereo baseline the disparity was measured with, in metres (> 0).
    Returns:
        ``A / (2 B)``, dimensionless; e.g. a 12 mm aperture on a 12 mm baseline gives 0.5.
    """
    for name, v in (("aperture_diameter_m", aperture_diameter_m), ("baseline_m", baseline_m)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive finite number, got {v!r}")
    return float(aperture_diameter_m) / (2.0 * float(baseline_m))


def coc_radius_px(disparity_px: np.ndarray, focus_disparity_px: float, strength: float,
                  max_radius_px: float) -> np.ndarray:
    """Signed circle-of-confusion radius in pixels.

    Args:
        disparity_px: (H, W) float disparity in pixels, all finite (larger = nearer).
        focus_disparity_px: the disparity that is rendered sharp, in pixels.
        strength: blur radius in pixels per pixel of disparity difference, >= 0 (see
            :func:`strength_from_aperture`).
        max_radius_px: the radius is clipped to this many pixels, >= 0.
    Returns:
        float32 (H, W) in ``[-max_radius_px, max_radius_px]``: ``strength * (d - d_focus)``. The
        magnitude is the blur radius; the sign orders the layers (positive = in front of the focal
        plane, negative = behind it).
    """
    r = np.float32(strength) * (np.asarray(disparity_px, np.float32) - np.float32(focus_disparity_px))
    return np.clip(r, -max_radius_px, max_radius_px).astype(np.float32, copy=False)


def disc_half_width(radius_px: float) -> int:
    """Half-width k of the (2k+1) x (2k+1) kernel that holds a disc of ``radius_px``: pixel i spans
    [i - 0.5, i + 0.5], so it is touched when |i| - 0.5 < radius."""
    return max(0, math.ceil(radius_px - 0.5 - 1e-9))


@lru_cache(maxsize=128)
def disc_kernel(radius_px: float) -> np.ndarray:
    """A normalised, anti-aliased disc: the point-spread function of a circular aperture.

    Args:
        radius_px: disc radius in pixels, >= 0. Radii below 0.5 give the 1 x 1 identity kernel.
    Returns:
        read-only float32 (2k+1, 2k+1), k = :func:`disc_half_width`; each entry is the fraction of
        that pixel covered by the disc, scaled so the kernel sums to 1.
    """
    if not (math.isfinite(radius_px) and radius_px >= 0):
        raise ValueError(f"radius_px must be finite and >= 0, got {radius_px!r}")
    k = disc_half_width(radius_px)
    if k == 0:
        kernel = np.ones((1, 1), np.float32)
    else:
        n = _DISC_SUPERSAMPLE
        offsets = (np.arange(n) + 0.5) / n - 0.5                     # sub-pixel sample centres
        axis = (np.arange(-k, k + 1)[:, None] + offsets[None, :]).ravel()
        inside = (axis[:, None] ** 2 + axis[None, :] ** 2) <= radius_px ** 2
        coverage = inside.reshape(2 * k + 1, n, 2 * k + 1, n).mean(axis=(1, 3))
        kernel = (coverage / coverage.sum()).astype(np.float32)
    kernel.flags.writeable = False
    return kernel
