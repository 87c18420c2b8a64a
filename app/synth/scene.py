"""A renderable scene: surfaces in the rig frame, the rig's focal length and baseline, light and sky.

Scene builders work in a convenient world frame (x right, y UP, z forward, ground at y = 0) and then
move everything into the rig frame of the wide camera (x right, y down, z forward, camera at the
origin) with :func:`world_to_rig`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.synth.environment import Fog, Lighting, Sky
from app.synth.surfaces import Surface, rotation_matrix


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything needed to render both views.

    Attributes:
        surfaces: planar surfaces in the rig frame (metres).
        focal_px: the wide camera's focal length in wide pixels.
        baseline_m: distance from the wide to the tele camera centre along x, metres.
        lighting: Lambertian light for surfaces with a normal (None: colours as they are).
        fog: optional haze.
        sky: what rays that hit nothing show (None: ``background``).
    """

    surfaces: list[Surface]
    focal_px: float
    baseline_m: float
    lighting: Lighting | None = None
    fog: Fog | None = None
    sky: Sky | None = None
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    meta: dict = field(default_factory=dict)


@dataclass(frozen=True)
class CameraPose:
    """The wide camera in the world frame: position (metres) and yaw/pitch/roll (radians) of its
    optical axis from world +z (positive pitch looks down, positive yaw turns right)."""

    position: tuple[float, float, float]
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    def world_to_rig(self) -> np.ndarray:
        """(4, 4) rigid transform from world (y up) to the rig frame (y down)."""
        flip = np.diag([1.0, -1.0, 1.0])
        R = flip @ rotation_matrix(self.yaw, self.pitch, self.roll).T
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = -R @ np.asarray(self.position, float)
        return T


def world_to_rig(surfaces: list[Surface], pose: CameraPose) -> tuple[list[Surface], np.ndarray]:
    """Surfaces moved into the rig frame, and the (3, 3) rotation to apply to world directions
    (sun, up)."""
    T = pose.world_to_rig()
    return [s.transformed(T) for s in surfaces], T[:3, :3]


def unit(v) -> tuple[float, float, float]:
    v = np.asarray(v, float)
    v = v / np.linalg.norm(v)
    return (float(v[0]), float(v[1]), float(v[2]))
