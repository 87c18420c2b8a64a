"""The tele-to-wide map at infinity as a 3x3 matrix: built from a similarity, applied to points, and read
back (centre, scale and roll, the unrolled rectangle, the corners, the distance between two maps).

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

Nothing here knows the rig (:mod:`app.geometry.tele_mapping` has the maps of a rig and the warps), so the
rig's estimate (:mod:`app.geometry.rig_estimate`) can read its map below the rig.
"""

from __future__ import annotations

import math

import numpy as np

from app.geometry.errors import RigError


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


def map_distance_px(H: np.ndarray, G: np.ndarray, tele_hw: tuple[int, int]) -> float:
    """The largest distance, in wide px, between where two maps send the tele image's corners (the rows and
    columns between move less: for similarities and mild homographies the corners bound them)."""
    return float(np.abs(map_corners_px(H, tele_hw) - map_corners_px(G, tele_hw)).max())
