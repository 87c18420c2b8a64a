"""Rendered tele-wide scenes with exact disparity for the fusion tests.

A scene is rendered at tele resolution (``zoom`` times the wide resolution) as the left view; the right view
is the same layers shifted by their disparity (backward warping per layer, nearest layer on top). The wide
image is the left view down-sampled by ``zoom``; the tele image is the right view's tele rectangle. This is
the geometry the T convention assumes, with exact ground truth (up to the down-sampling)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from app.geometry import TeleWideRig


@dataclass
class Scene:
    wide: np.ndarray       # (H, W, 3) uint8
    tele: np.ndarray       # (h, w, 3) uint8
    disparity: np.ndarray  # (H, W) float32, wide px, left (wide) view
    rig: TeleWideRig
    visible: np.ndarray    # (H, W) bool, the wide pixel's match lies inside the tele image, unoccluded


def texture(rng: np.random.Generator, hw: tuple[int, int], tint: tuple[float, float, float]) -> np.ndarray:
    """Multi-scale random texture, float32 (h, w, 3) in 0-255, with a colour tint per layer."""
    h, w = hw
    acc = np.zeros((h, w), np.float32)
    for cell in (3, 9, 27):
        small = rng.random((h // cell + 2, w // cell + 2)).astype(np.float32)
        big = cv2.resize(small, (w + 2 * cell, h + 2 * cell), interpolation=cv2.INTER_CUBIC)
        acc += big[cell:cell + h, cell:cell + w]  # cropped: cubic resize rings at the borders
    acc = (acc - acc.min()) / (acc.max() - acc.min() + 1e-6)
    return np.clip(acc[..., None] * np.array(tint, np.float32)[None, None, :] * 255, 0, 255)


def _shift_rows(img: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """Right view of a layer: right(x, y) = left(x + d(x, y), y), with d given on the right grid."""
    h, w = disp.shape
    mx = (np.arange(w, dtype=np.float32)[None, :] + disp).astype(np.float32)
    my = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w)).astype(np.float32)
    return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def render_scene(wide_hw=(96, 192), zoom=2, seed=0, ground_slope=0.0, bg_disp=6.0, box=(0.4, 0.3, 0.75, 0.7),
                 box_disp=14.0, tele_gain=1.0) -> Scene:
    """A textured background (fronto-parallel, or a ground plane whose disparity grows downward at
    ``ground_slope`` wide px per wide row) and a nearer fronto-parallel box.

    ``box`` is (x0, y0, x1, y1) as fractions of the wide frame; disparities are in wide px. ``tele_gain``
    scales the tele image's brightness (a photometric difference between the cameras).
    """
    rng = np.random.default_rng(seed)
    H, W = wide_hw
    h, w = H * zoom, W * zoom
    rows = np.arange(h, dtype=np.float32)[:, None] / zoom  # wide rows
    bg_wide = np.broadcast_to(bg_disp + ground_slope * rows, (h, w)).astype(np.float32)
    # the right view reads the background at x + d; the ground plane's d depends on y only, so the same
    # map is exact on both grids
    bg_tex = texture(rng, (h, w), (1.0, 0.9, 0.8))
    box_tex = texture(rng, (h, w), (0.5, 0.8, 1.0))
    bx0, by0, bx1, by1 = (round(box[0] * w), round(box[1] * h), round(box[2] * w), round(box[3] * h))
    box_mask = np.zeros((h, w), bool)
    box_mask[by0:by1, bx0:bx1] = True
    left = np.where(box_mask[..., None], box_tex, bg_tex)
    disp_hr = np.where(box_mask, box_disp, bg_wide)  # wide px, on the left grid
    right_bg = _shift_rows(bg_tex, bg_wide * zoom)
    right_box = _shift_rows(box_tex, np.full((h, w), box_disp * zoom, np.float32))
    box_right = np.zeros((h, w), bool)
    shift = round(box_disp * zoom)
    box_right[by0:by1, max(0, bx0 - shift):max(0, bx1 - shift)] = True
    right = np.where(box_right[..., None], right_box, right_bg)
    wide = cv2.resize(left, (W, H), interpolation=cv2.INTER_AREA)
    rig = TeleWideRig.centred((H, W), float(zoom))
    x0, y0, x1, y1 = rig.tele_rect
    tele = right[y0 * zoom:y1 * zoom, x0 * zoom:x1 * zoom] * tele_gain
    th, tw = rig.tele_hw
    if tele.shape[:2] != (th, tw):  # odd sizes: the rig's tele has a pixel less than the rectangle * zoom
        tele = cv2.resize(tele, (tw, th), interpolation=cv2.INTER_AREA)
    disparity = cv2.resize(disp_hr, (W, H), interpolation=cv2.INTER_NEAREST)
    visible = _visible_in_tele(disp_hr * zoom, box_mask, box_right, (x0 * zoom, x1 * zoom))
    visible = cv2.resize(visible.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST).astype(bool)
    return Scene(np.clip(wide, 0, 255).astype(np.uint8), np.clip(tele, 0, 255).astype(np.uint8),
                 disparity.astype(np.float32), rig, visible)


def _visible_in_tele(disp: np.ndarray, box_left: np.ndarray, box_right: np.ndarray,
                     cols: tuple[int, int]) -> np.ndarray:
    """Left pixels whose match x - d lies in the tele's columns and shows the same layer (not occluded)."""
    h, w = disp.shape
    xr = np.rint(np.arange(w)[None, :] - disp).astype(int)
    inside = (xr >= cols[0]) & (xr < cols[1])
    same_layer = box_left == box_right[np.arange(h)[:, None], np.clip(xr, 0, w - 1)]
    return inside & same_layer


@pytest.fixture(scope="session")
def box_scene() -> Scene:
    """A fronto-parallel background at 6 px and a box at 14 px; the tele is 20 % darker."""
    return render_scene(tele_gain=0.8)


@pytest.fixture(scope="session")
def ground_scene() -> Scene:
    """A slanted ground plane (disparity 4 px at the top to 16.5 px at the bottom) and a box."""
    return render_scene(wide_hw=(96, 192), ground_slope=0.13, bg_disp=4.0, box=(0.42, 0.35, 0.6, 0.6),
                        box_disp=20.0, seed=3)
