"""Shading of a rasterised view: texture, light and haze per visible surface, sky elsewhere.

Shading is deferred: :func:`app.synth.raster.rasterize` first decides the nearest surface per pixel,
then each surface is textured only where it is visible, so overdraw costs depth tests only.
"""

from __future__ import annotations

import numpy as np

from app.synth.camera import PinholeCamera
from app.synth.raster import Raster, rasterize
from app.synth.scene import Scene


def render_view(scene: Scene, cam: PinholeCamera, raster: Raster | None = None) -> tuple[np.ndarray, Raster]:
    """(H, W, 3) float32 linear-ish RGB (about [0, 1], not clipped) of ``cam``, and its raster."""
    if raster is None:
        raster = rasterize(scene.surfaces, cam)
    H, W = cam.hw
    rgb = np.empty((H * W, 3), np.float32)
    flat = raster.index.ravel()
    order = np.argsort(flat, kind="stable")
    counts = np.bincount(flat + 1, minlength=len(scene.surfaces) + 1)
    starts = np.concatenate([[0], np.cumsum(counts)])
    inv = raster.inv_depth.ravel()
    for k in np.flatnonzero(counts):
        pix = order[starts[k]:starts[k + 1]]
        xs = (pix % W).astype(np.float32)
        ys = (pix // W).astype(np.float32)
        if k == 0:  # index -1: no surface
            if scene.sky is not None:
                rgb[pix] = scene.sky.colour(cam.ray_directions(xs, ys))
            else:
                rgb[pix] = np.asarray(scene.background, np.float32)
            continue
        s = scene.surfaces[k - 1]
        view = raster.views[k - 1]
        u, v = view.uv(xs, ys)
        col = s.material.colour(u, v, view.footprint(xs, ys, u, v))
        if scene.lighting is not None and s.normal is not None:
            n = np.asarray(s.normal, float)
            # Flat planes are lit on the side the camera sees.
            if np.dot(n, np.asarray(cam.centre) - s.corner_points[0]) < 0:
                n = -n
            col *= scene.lighting.shade(n)[None]
        if scene.fog is not None:
            col = scene.fog.apply(col, 1.0 / inv[pix])
        rgb[pix] = col
    return rgb.reshape(H, W, 3), raster
