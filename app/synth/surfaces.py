"""Planar surfaces: the only geometry the renderer knows.

A surface is a plane with a 2-D parameter domain. Its ``plane`` matrix P (4, 3) maps parameters
(u, v) to a homogeneous world point ``X_h = P @ (u, v, 1)``; any camera ``Pi`` (3, 4) then sees the
surface through the homography ``Pi @ P``, so per pixel the parameters, the depth and the coverage are
exact closed forms (see :mod:`app.synth.raster`). Two parametrisations are used:

* rectangles (:func:`quad`, :func:`box`): ``X = O + u * a + v * b`` with unit edges a, b, so (u, v)
  are metres along the edges and the domain is ``[0, len_a] x [0, len_b]``;
* layers of a photo (:func:`layer`): (u, v) are wide-image pixel coordinates and the plane is given by
  its inverse depth ``1 / z = l . (u, v, 1)`` along the wide camera's rays, so the layer re-projects
  onto exactly its own pixels in the wide view.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import Protocol

import numpy as np


class Domain(Protocol):
    def contains(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """bool mask of parameters inside the domain (same shape as u)."""

    def corners(self) -> np.ndarray:
        """(4, 2) parameter corners of a convex region that bounds the domain."""


@dataclass(frozen=True)
class RectDomain:
    """``u0 <= u <= u1`` and ``v0 <= v <= v1``."""

    u0: float
    u1: float
    v0: float
    v1: float

    def contains(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (u >= self.u0) & (u <= self.u1) & (v >= self.v0) & (v <= self.v1)

    def corners(self) -> np.ndarray:
        return np.array([[self.u0, self.v0], [self.u1, self.v0], [self.u1, self.v1], [self.u0, self.v1]])


@dataclass(frozen=True, eq=False)
class RankDomain:
    """Parameters (wide pixels) whose label has a depth rank of at least ``min_rank``.

    ``rank_map`` (h, w) int holds the nearness rank (0 is the farthest) of the layer visible in each
    cell of a grid of ``scale`` = (sx, sy) cells per wide pixel; a finer grid than the wide image keeps
    layer boundaries sharp in the magnified tele view. A layer of rank k covers its own cells and those
    of every nearer layer, so that it continues behind its occluders and a second view never looks
    through a hole.
    """

    rank_map: np.ndarray
    min_rank: int
    bbox: tuple[float, float, float, float]  # (u0, v0, u1, v1) parameter bounds of the covered cells
    scale: tuple[float, float] = (1.0, 1.0)

    def cells(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inside, col, row): the grid cell holding each parameter, clipped, and whether it exists."""
        h, w = self.rank_map.shape
        ci = np.floor((u + 0.5) * self.scale[0])
        ri = np.floor((v + 0.5) * self.scale[1])
        inside = (ci >= 0) & (ci < w) & (ri >= 0) & (ri < h)
        return inside, np.clip(ci, 0, w - 1).astype(np.intp), np.clip(ri, 0, h - 1).astype(np.intp)

    def contains(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        inside, ci, ri = self.cells(u, v)
        return inside & (self.rank_map[ri, ci] >= self.min_rank)

    def corners(self) -> np.ndarray:
        u0, v0, u1, v1 = self.bbox
        return RectDomain(u0, u1, v0, v1).corners()


@dataclass(frozen=True, eq=False)
class Surface:
    """A plane, its domain, what it looks like, and how it is lit.

    Attributes:
        plane: (4, 3) float64, parameters to homogeneous world point (metres, rig frame).
        domain: which parameters exist.
        material: an object with ``colour(u, v, footprint) -> (N, 3)`` (see :mod:`app.synth.materials`).
        normal: (3,) unit normal (any side) or None for unlit surfaces (photo layers).
        cull: True for faces of closed solids: skipped by a camera on their back side.
    """

    plane: np.ndarray
    domain: Domain
    material: object
    normal: np.ndarray | None = None
    cull: bool = False

    def transformed(self, T: np.ndarray) -> Surface:
        """The surface moved by a rigid transform T (4, 4) (rotation + translation; reflections of the
        axes are allowed, which is why the normal is transformed with R and not recomputed)."""
        n = None if self.normal is None else T[:3, :3] @ self.normal
        return replace(self, plane=T @ self.plane, normal=n)

    @cached_property
    def corner_points(self) -> np.ndarray:
        """(4, 3) world points of the domain's bounding corners (cached: the renderer needs them for
        every camera)."""
        c = self.domain.corners()
        X = self.plane @ np.vstack([c.T, np.ones(len(c))])
        return (X[:3] / X[3]).T


def _unit(v: np.ndarray) -> tuple[np.ndarray, float]:
    n = float(np.sqrt(v @ v))
    return v / n, n


def quad(origin, edge_a, edge_b, material, cull: bool = False, normal: np.ndarray | None = None) -> Surface:
    """The parallelogram ``origin + s * edge_a + t * edge_b`` for s, t in [0, 1]; (u, v) in metres.

    ``normal`` defaults to the unit ``edge_a x edge_b``.
    """
    o, a, b = (np.asarray(x, float) for x in (origin, edge_a, edge_b))
    (ua, la), (ub, lb) = _unit(a), _unit(b)
    if la <= 0 or lb <= 0:
        raise ValueError("a quad needs two non-zero edges")
    P = np.zeros((4, 3))
    P[:3, 0], P[:3, 1], P[:3, 2], P[3, 2] = ua, ub, o, 1.0
    if normal is None:
        normal = _unit(np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]))[0]
    return Surface(P, RectDomain(0.0, la, 0.0, lb), material, normal, cull)


def box(centre, size, materials, rotation: np.ndarray | None = None) -> list[Surface]:
    """The six faces of a box, outward normals, culled from behind.

    Args:
        centre: (3,) metres.
        size: (sx, sy, sz) full extents along the box's own axes, metres.
        materials: one material, or a dict with keys among ``"+x", "-x", "+y", "-y", "+z", "-z"`` and
            ``"default"`` (faces not named use the default; a face mapped to None is left out).
        rotation: (3, 3) box axes in the world (columns); identity by default.
    The face normal to axis k is parametrised with u along the lower of the other two axes and v along
    the higher one, in metres from the face's corner at the lowest coordinates, so textures keep a
    fixed scale on every face (for an upright box, u is the height on the +-x faces and v on the +-z
    faces).
    """
    c = np.asarray(centre, float)
    R = np.eye(3) if rotation is None else np.asarray(rotation, float)
    half = np.asarray(size, float) / 2.0
    faces = []
    for axis in range(3):
        i, j = [k for k in range(3) if k != axis]
        a, b = R[:, i] * (2 * half[i]), R[:, j] * (2 * half[j])
        for sign in (1.0, -1.0):
            key = ("+" if sign > 0 else "-") + "xyz"[axis]
            mat = materials.get(key, materials.get("default")) if isinstance(materials, dict) else materials
            if mat is None:
                continue
            n = R[:, axis] * sign
            faces.append(quad(c + n * half[axis] - a / 2 - b / 2, a, b, mat, cull=True, normal=n))
    return faces


def layer(inv_depth_plane: np.ndarray, focal_px: float, cx: float, cy: float, domain: Domain,
          material) -> Surface:
    """A photo layer seen by the wide camera at the origin: wide pixel (u, v) -> the point on the
    plane with inverse depth ``l . (u, v, 1)`` (1/m) along that pixel's ray.

    ``X_h = (K^-1 (u, v, 1), l . (u, v, 1))`` is homogeneous with ``X = z K^-1 (u, v, 1)``.
    """
    Kinv = np.array([[1 / focal_px, 0, -cx / focal_px], [0, 1 / focal_px, -cy / focal_px], [0, 0, 1.0]])
    P = np.vstack([Kinv, np.asarray(inv_depth_plane, float)[None]])
    return Surface(P, domain, material, None, False)


def rotation_matrix(yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """(3, 3) rotation: roll about z, then pitch about x, then yaw about y (radians), composed as
    ``Ry(yaw) @ Rx(pitch) @ Rz(roll)``."""
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    Rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return Ry @ Rx @ Rz
