"""Where each tele pixel looks, in wide pixels: the tele-to-wide map of a rectified rig, and the warps
that use it (rectifying a tele image, and rendering the tele a given rig would see). The map itself, a
3x3 matrix from tele to wide pixels at infinity, and its model are :mod:`app.geometry.homography`'s.

:class:`app.geometry.rig.TeleWideRig` describes only axis-aligned integer rectangles. Any other map is
brought to that form by :func:`rectify_tele`: the tele is resampled onto the integer rectangle that
:func:`rectified_rig` picks, so that the stereo matchers see rows that match the wide image's rows.
"""

from __future__ import annotations

import cv2
import numpy as np

from app.geometry.errors import RigError
from app.geometry.homography import map_centre_scale_rotation, map_rect_px, similarity_tele_to_wide
from app.geometry.rig import ASPECT_TOLERANCE, TeleWideRig

# A rectified tele whose sampling grid is within this of the input's is returned unchanged (pixels).
_IDENTITY_TOL_PX = 1e-3


def rig_tele_to_wide(rig: TeleWideRig) -> np.ndarray:
    """The 3x3 map at infinity that a :class:`TeleWideRig` assumes: its tele image stretched over its
    rectangle exactly as :func:`cv2.resize` stretches it (pixel-centre aligned)."""
    x0, y0, x1, y1 = rig.tele_rect
    th, tw = rig.tele_hw
    sx, sy = (x1 - x0) / tw, (y1 - y0) / th
    return np.array([[sx, 0.0, x0 - 0.5 + 0.5 * sx],
                     [0.0, sy, y0 - 0.5 + 0.5 * sy],
                     [0.0, 0.0, 1.0]])


def perturbed_map(rig: TeleWideRig, scale_factor: float = 1.0, rotation_deg: float = 0.0,
                  shift_y_px: float = 0.0, shift_x_px: float = 0.0) -> np.ndarray:
    """The map of ``rig``'s tele after a real module's deviations: its FOV scaled by ``scale_factor``
    about its own centre (1.03 = the tele sees 3 % more), rolled by ``rotation_deg`` and shifted by
    (``shift_x_px``, ``shift_y_px``) wide px. For building perturbed rigs from real pairs."""
    (cx, cy), s, theta = map_centre_scale_rotation(rig_tele_to_wide(rig), rig.tele_hw)
    return similarity_tele_to_wide((cx + shift_x_px, cy + shift_y_px), s * scale_factor, theta + rotation_deg,
                                   rig.tele_hw)


def rectified_rig(H: np.ndarray, wide_hw: tuple[int, int], tele_hw: tuple[int, int]) -> TeleWideRig:
    """The axis-aligned integer rig closest to the map ``H``.

    Its rectangle is :func:`map_rect_px` rounded and clipped to the wide frame. Its tele image keeps the
    tele's pixel count (a property of the sensor) whenever the rectangle's aspect allows it, within half
    the rig's aspect tolerance; a rectangle the frame clipped gets the tele's pixels per wide pixel instead.
    """
    H_, W = wide_hw
    fx0, fy0, fx1, fy1 = map_rect_px(H, tele_hw)
    x0, y0 = max(0, round(fx0)), max(0, round(fy0))
    x1, y1 = min(W, round(fx1)), min(H_, round(fy1))
    if x1 - x0 < 4 or y1 - y0 < 4:
        raise RigError(f"the tele FOV ({fx0:.1f}, {fy0:.1f}, {fx1:.1f}, {fy1:.1f}) hardly overlaps the "
                       f"{W}x{H_} wide image")
    th, tw = tele_hw
    if abs(((x1 - x0) / tw) / ((y1 - y0) / th) - 1) <= ASPECT_TOLERANCE / 2:
        return TeleWideRig.from_rect(wide_hw, (x0, y0, x1, y1), tele_hw)
    s = map_centre_scale_rotation(H, tele_hw)[1]
    return TeleWideRig.from_rect(wide_hw, (x0, y0, x1, y1), (max(4, round((y1 - y0) / s)), max(4, round((x1 - x0) / s))))


def _grid_to_source(H: np.ndarray, rig: TeleWideRig) -> np.ndarray:
    """3x3 from the rectified tele's pixels (the rig's grid) to the source tele's pixels."""
    return np.linalg.inv(H) @ rig_tele_to_wide(rig)


def rectify_tele(tele: np.ndarray, H: np.ndarray, rig: TeleWideRig) -> np.ndarray:
    """The tele image resampled onto the grid ``rig`` assumes (:func:`rectified_rig`), so that its row v
    sees the same scene rows as the wide image's rows of the rig's rectangle.

    Args:
        tele: (h, w) or (h, w, C) image, the source tele; ``H`` is its tele-to-wide map.
        H: 3x3 map at infinity from the source tele's pixels to wide px.
        rig: the axis-aligned rig to rectify to; its tele_hw is the output size.
    Returns:
        an image of ``rig.tele_hw`` with the tele's dtype and channels (bicubic; pixels whose source lies
        outside the tele take the nearest border pixel, a few at the corners of a rolled tele). The input
        itself when no resampling is needed.
    """
    M = _grid_to_source(H, rig)
    th, tw = rig.tele_hw
    if tele.shape[:2] == (th, tw) and np.abs(M - np.eye(3)).max() * max(th, tw) < _IDENTITY_TOL_PX:
        return tele
    flags = cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP
    if np.abs(M[2, :2]).max() < 1e-12:
        return cv2.warpAffine(tele, (M[:2] / M[2, 2]).astype(np.float64), (tw, th), flags=flags,
                              borderMode=cv2.BORDER_REPLICATE)
    return cv2.warpPerspective(tele, M, (tw, th), flags=flags, borderMode=cv2.BORDER_REPLICATE)


def render_tele(right: np.ndarray, H: np.ndarray, tele_hw: tuple[int, int]) -> np.ndarray:
    """The tele image a rig with map ``H`` records, given the right camera's wide-sized rectified image:
    tele(u, v) = right(H(u, v)). How tests and benchmarks build perturbed rigs from real stereo pairs.

    Args:
        right: (H, W) or (H, W, C) image in the wide camera's pixels (the right view of a rectified pair).
        H: 3x3 tele-to-wide map (wide px = right px at infinity).
        tele_hw: (h, w) of the tele image to render.
    """
    th, tw = tele_hw
    flags = cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP
    return cv2.warpPerspective(right, H, (tw, th), flags=flags, borderMode=cv2.BORDER_REPLICATE)
