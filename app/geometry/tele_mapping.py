"""Where each tele pixel looks, in wide pixels: the tele-to-wide map of a rectified rig, and the warps
that use it (rectifying a tele image, and rendering the tele a given rig would see).

Model. Both cameras are rectified to a common image plane and the baseline is horizontal, so a scene
point at wide pixel (x, y) with disparity d (wide px) is seen by the tele where the *map at infinity*
``H`` sends the tele pixel (u, v)::

    (x - d, y) = H(u, v)

``H`` is a 3x3 projective matrix from tele pixels to wide pixels (pixel centres at integer
coordinates, as OpenCV's warps use them). For a tele that is only scaled, rolled and shifted against the
wide camera it is a similarity about the tele image's centre (uc, vc) = ((w - 1) / 2, (h - 1) / 2)::

    H(u, v) = (cx, cy) + s * R(theta) @ (u - uc, v - vc)

with s in wide px per tele px (1 / zoom_px), theta in radians (positive turns the tele's rows
clockwise on screen, y pointing down) and (cx, cy) the tele centre in wide px. A perfect centred 2x rig
is ``TeleWideRig.centred``'s rectangle: s = rect width / tele width, theta = 0.

:class:`app.geometry.rig.TeleWideRig` describes only axis-aligned integer rectangles. Any other map is
brought to that form by :func:`rectify_tele`: the tele is resampled onto the integer rectangle that
:func:`rectified_rig` picks, so that the stereo matchers see rows that match the wide image's rows.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from app.geometry.rig import ASPECT_TOLERANCE, RigError, TeleWideRig

# A rectified tele whose sampling grid is within this of the input's is returned unchanged (pixels).
_IDENTITY_TOL_PX = 1e-3


def tele_centre_px(tele_hw: tuple[int, int]) -> tuple[float, float]:
    """(uc, vc): the centre of a tele image of ``tele_hw`` = (h, w), in tele pixels."""
    return (tele_hw[1] - 1) / 2.0, (tele_hw[0] - 1) / 2.0


def similarity_tele_to_wide(centre_px: tuple[float, float], scale_wide_per_tele: float, rotation_deg: float,
                            tele_hw: tuple[int, int]) -> np.ndarray:
    """The 3x3 map at infinity of a scaled, rolled and shifted tele (see the module docstring).

    Args:
        centre_px: (cx, cy), where the tele image's centre lands, wide px.
        scale_wide_per_tele: s, wide pixels per tele pixel (> 0).
        rotation_deg: theta in degrees, positive = the tele's rows turn clockwise on screen.
        tele_hw: (h, w) of the tele image in tele px.
    """
    if not (math.isfinite(scale_wide_per_tele) and scale_wide_per_tele > 0):
        raise RigError(f"tele scale must be a positive number of wide px per tele px, got {scale_wide_per_tele!r}")
    uc, vc = tele_centre_px(tele_hw)
    t = math.radians(rotation_deg)
    a, b = scale_wide_per_tele * math.sin(t), scale_wide_per_tele * math.cos(t)
    cx, cy = centre_px
    return np.array([[b, -a, cx - b * uc + a * vc],
                     [a, b, cy - a * uc - b * vc],
                     [0.0, 0.0, 1.0]])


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


def apply_map(H: np.ndarray, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) = H(u, v) for arrays of points (any matching shapes)."""
    u = np.asarray(u, np.float64)
    v = np.asarray(v, np.float64)
    w = H[2, 0] * u + H[2, 1] * v + H[2, 2]
    return (H[0, 0] * u + H[0, 1] * v + H[0, 2]) / w, (H[1, 0] * u + H[1, 1] * v + H[1, 2]) / w


def map_centre_scale_rotation(H: np.ndarray, tele_hw: tuple[int, int]) -> tuple[tuple[float, float], float, float]:
    """((cx, cy) wide px, s wide px per tele px, theta degrees) of a map, read at the tele centre: for a
    similarity these are its exact parameters, for a homography its local ones."""
    uc, vc = tele_centre_px(tele_hw)
    cx, cy = apply_map(H, np.array(uc), np.array(vc))
    eps = 0.5
    xu, yu = apply_map(H, np.array([uc - eps, uc + eps]), np.array([vc, vc]))
    xv, yv = apply_map(H, np.array([uc, uc]), np.array([vc - eps, vc + eps]))
    J = np.array([[xu[1] - xu[0], xv[1] - xv[0]], [yu[1] - yu[0], yv[1] - yv[0]]]) / (2 * eps)
    scale = math.sqrt(abs(np.linalg.det(J)))
    rotation = math.degrees(math.atan2(J[1, 0] - J[0, 1], J[0, 0] + J[1, 1]))
    return (float(cx), float(cy)), scale, rotation


def map_rect_px(H: np.ndarray, tele_hw: tuple[int, int]) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) in wide px, in :class:`TeleWideRig`'s half-open convention but not rounded: the
    axis-aligned rectangle of the map's centre and scale, i.e. the tele FOV once its roll is undone."""
    (cx, cy), s, _ = map_centre_scale_rotation(H, tele_hw)
    half_w, half_h = s * tele_hw[1] / 2.0, s * tele_hw[0] / 2.0
    return cx + 0.5 - half_w, cy + 0.5 - half_h, cx + 0.5 + half_w, cy + 0.5 + half_h


def map_corners_px(H: np.ndarray, tele_hw: tuple[int, int]) -> np.ndarray:
    """(4, 2) wide-pixel corners of the tele image's outer border (top-left, top-right, bottom-right,
    bottom-left): the quadrilateral to draw on the wide image."""
    th, tw = tele_hw
    u = np.array([-0.5, tw - 0.5, tw - 0.5, -0.5])
    v = np.array([-0.5, -0.5, th - 0.5, th - 0.5])
    x, y = apply_map(H, u, v)
    return np.stack([x + 0.5, y + 0.5], axis=1)  # +0.5: half-open pixel-index convention, as tele_rect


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


def map_distance_px(H: np.ndarray, G: np.ndarray, tele_hw: tuple[int, int]) -> float:
    """The largest distance, in wide px, between where two maps send the tele image's corners (the rows and
    columns between move less: for similarities and mild homographies the corners bound them)."""
    return float(np.abs(map_corners_px(H, tele_hw) - map_corners_px(G, tele_hw)).max())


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
