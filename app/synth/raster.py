"""Exact per-pixel visibility of planar surfaces: a z-buffer over closed-form ray-plane hits.

For a surface with plane matrix P (4, 3) and a camera Pi (3, 4), ``Hm = Pi @ P`` maps parameters to
pixels. Inverting it, a pixel centre ``x = (x, y, 1)`` gives ``q = Hm^-1 x``, and

* the surface parameters hit by that pixel's ray are ``(u, v) = (q0 / q2, q1 / q2)``,
* the inverse depth (1/m, along the camera's optical axis) is ``P[3] . q`` -- affine in the pixel
  coordinates, which is why a plane's disparity map is affine.

Nothing is approximated: each pixel's depth and parameters are those of the exact intersection of its
centre ray with the plane, so GT disparity and texture come from the same point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.synth.camera import PinholeCamera
from app.synth.surfaces import Surface

NEAR_M = 0.05


@dataclass(frozen=True)
class Raster:
    """Per-pixel visibility of one camera.

    inv_depth: (H, W) float32 1/m of the nearest surface, 0 where no surface (sky).
    index: (H, W) int32 index of that surface in the rendered list, -1 where none.
    views: per surface, how this camera sees it (None where it is culled or out of view).
    """

    inv_depth: np.ndarray
    index: np.ndarray
    views: list


@dataclass(frozen=True)
class SurfaceView:
    """How one camera sees one surface: ``G = (Pi @ P)^-1`` (3, 3) and the inverse-depth row
    ``e = P[3] @ G`` (3,), both float64."""

    G: np.ndarray
    e: np.ndarray

    def uv(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface parameters (u, v) hit by the rays through pixel coordinates (broadcastable)."""
        # Python floats keep float32 inputs float32 (numpy scalars would promote to float64).
        G = self.G.tolist()
        q0 = G[0][0] * x + (G[0][1] * y + G[0][2])
        q1 = G[1][0] * x + (G[1][1] * y + G[1][2])
        q2 = G[2][0] * x + (G[2][1] * y + G[2][2])
        with np.errstate(divide="ignore", invalid="ignore"):
            return q0 / q2, q1 / q2

    def inv_depth(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Inverse depth (1/m) of the plane along the rays through pixel coordinates; <= 0 behind."""
        e = self.e.tolist()
        return e[0] * x + (e[1] * y + e[2])

    def footprint(self, x: np.ndarray, y: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Parameter units covered by one pixel: a blend of the Jacobian d(u, v)/d(x, y)'s singular
        values that stays sharp on frontal surfaces and limits aliasing on grazing ones."""
        G = self.G.tolist()
        q2 = G[2][0] * x + (G[2][1] * y + G[2][2])
        a = (G[0][0] - u * G[2][0]) / q2
        b = (G[0][1] - u * G[2][1]) / q2
        c = (G[1][0] - v * G[2][0]) / q2
        d = (G[1][1] - v * G[2][1]) / q2
        t = a * a + b * b + c * c + d * d
        det = np.abs(a * d - b * c)
        disc = np.sqrt(np.maximum(t * t - 4 * det * det, 0))
        s_max = np.sqrt((t + disc) / 2)
        s_min = np.sqrt(np.maximum((t - disc) / 2, 0))
        # Without anisotropic filtering, s_max over-blurs the far road and s_min aliases; a mip level
        # from s_max / 3 (like 3 anisotropic taps) looks closest to a supersampled reference.
        return np.maximum(s_min, s_max / 3)


def _views(planes: np.ndarray, cam: PinholeCamera) -> list[SurfaceView | None]:
    """How ``cam`` sees each of a stack of (N, 4, 3) plane matrices; None for a plane seen exactly
    edge-on (its homography is singular)."""
    Hm = np.einsum("ij,njk->nik", cam.projection(), planes)
    scale = np.abs(Hm).max(axis=(1, 2))
    ok = np.abs(np.linalg.det(Hm)) > 1e-12 * scale ** 3
    G = np.zeros_like(Hm)
    G[ok] = np.linalg.inv(Hm[ok])
    e = np.einsum("nj,njk->nk", planes[:, 3, :], G)
    return [SurfaceView(G[k], e[k]) if ok[k] else None for k in range(len(planes))]


def _clip_near(pts: np.ndarray, near_m: float) -> np.ndarray:
    """Sutherland-Hodgman of a polygon (K, 3) in camera coordinates against z >= near: a plane
    crossing behind the camera (the ground) projects to a finite box only after clipping."""
    out = []
    for k in range(len(pts)):
        p, q = pts[k], pts[(k + 1) % len(pts)]
        if p[2] >= near_m:
            out.append(p)
        if (p[2] >= near_m) != (q[2] >= near_m):
            t = (near_m - p[2]) / (q[2] - p[2])
            out.append(p + t * (q - p))
    return np.array(out).reshape(-1, 3)


def _pixel_boxes(surfaces: list[Surface], cam: PinholeCamera, near_m: float) -> list[tuple | None]:
    """Per surface the integer (x0, y0, x1, y1) half-open pixel box around its projection, clipped to
    the image; None when it is culled, behind the near plane or outside the image."""
    C = np.asarray(cam.centre, float)
    rel = np.stack([s.corner_points for s in surfaces]) - C  # (N, 4, 3)
    z = rel[..., 2]
    normals = np.stack([np.zeros(3) if s.normal is None else s.normal for s in surfaces])
    cull = np.array([s.cull for s in surfaces])
    # Faces of closed solids whose outside looks away from the camera are hidden by the solid.
    culled = cull & (np.einsum("nk,nk->n", normals, -rel[:, 0]) <= 0)
    front = (z >= near_m).all(1)
    live = ~culled & (z >= near_m).any(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = cam.cx + cam.fx * rel[..., 0] / z
        ys = cam.cy + cam.fy * rel[..., 1] / z
    bx = np.stack([xs.min(1), ys.min(1), xs.max(1), ys.max(1)], 1)
    for k in np.flatnonzero(live & ~front):  # crossing the near plane: clip, then project
        c = _clip_near(rel[k], near_m)
        px, py = cam.cx + cam.fx * c[:, 0] / c[:, 2], cam.cy + cam.fy * c[:, 1] / c[:, 2]
        bx[k] = (px.min(), py.min(), px.max(), py.max())
    H, W = cam.hw
    x0 = np.clip(np.floor(np.nan_to_num(bx[:, 0], nan=W)), 0, W).astype(int)
    y0 = np.clip(np.floor(np.nan_to_num(bx[:, 1], nan=H)), 0, H).astype(int)
    x1 = np.clip(np.ceil(np.nan_to_num(bx[:, 2], nan=-1)) + 1, 0, W).astype(int)
    y1 = np.clip(np.ceil(np.nan_to_num(bx[:, 3], nan=-1)) + 1, 0, H).astype(int)
    live &= (x0 < x1) & (y0 < y1)
    return [(int(x0[k]), int(y0[k]), int(x1[k]), int(y1[k])) if live[k] else None for k in range(len(surfaces))]


def rasterize(surfaces: list[Surface], cam: PinholeCamera, near_m: float = NEAR_M) -> Raster:
    """Nearest surface per pixel centre of ``cam``; ties keep the earlier surface."""
    H, W = cam.hw
    inv = np.zeros((H, W), np.float32)
    idx = np.full((H, W), -1, np.int32)
    views: list[SurfaceView | None] = [None] * len(surfaces)
    if not surfaces:
        return Raster(inv, idx, views)
    boxes = _pixel_boxes(surfaces, cam, near_m)
    live = [k for k, b in enumerate(boxes) if b is not None]
    if live:
        for k, view in zip(live, _views(np.stack([surfaces[k].plane for k in live]), cam)):
            views[k] = view
    max_inv = np.float32(1.0 / near_m)
    for k in live:
        view = views[k]
        if view is None:
            continue
        x0, y0, x1, y1 = boxes[k]
        xs = np.arange(x0, x1, dtype=np.float32)[None, :]
        ys = np.arange(y0, y1, dtype=np.float32)[:, None]
        w = view.inv_depth(xs, ys)
        zb = inv[y0:y1, x0:x1]
        hit = (w > zb) & (w < max_inv)
        n_hit = int(np.count_nonzero(hit))
        if n_hit == 0:
            continue
        if n_hit < hit.size // 4:
            # Mostly hidden (a far photo layer behind nearer ones): test the domain at the few
            # pixels that pass the depth test only.
            r, c = np.nonzero(hit)
            keep = surfaces[k].domain.contains(*view.uv(c.astype(np.float32) + x0, r.astype(np.float32) + y0))
            r, c = r[keep], c[keep]
            zb[r, c] = w[r, c]
            idx[y0 + r, x0 + c] = k
            continue
        hit &= surfaces[k].domain.contains(*view.uv(xs, ys))
        zb[hit] = w[hit]
        idx[y0:y1, x0:x1][hit] = k
    return Raster(inv, idx, views)
