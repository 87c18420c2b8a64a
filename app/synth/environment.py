"""Light, haze and sky: the parts of a scene that are not surfaces.

Directions are unit vectors in the rig frame (x right, y down, z forward). The sky is a function of
the viewing direction only, i.e. it lies at infinity: both cameras see it at the same pixel
direction, with zero disparity, and its GT is invalid (NaN).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from app.synth.textures import remap_points


@dataclass(frozen=True)
class Lighting:
    """Lambertian shading: ``ambient + sun * max(0, n . to_sun)``, per RGB channel.

    ``to_sun`` (3,) points from the surface towards the light.
    """

    to_sun: tuple[float, float, float]
    sun: tuple[float, float, float]
    ambient: tuple[float, float, float]

    def shade(self, normal: np.ndarray) -> np.ndarray:
        """(3,) RGB factor for a flat surface with unit ``normal`` facing the viewer."""
        lam = max(0.0, float(np.dot(normal, self.to_sun)))
        return np.asarray(self.ambient, np.float32) + np.asarray(self.sun, np.float32) * np.float32(lam)


@dataclass(frozen=True)
class Fog:
    """Atmospheric perspective (a monocular depth cue): blend towards ``colour`` with transmittance
    ``exp(-z / distance_m)``."""

    colour: tuple[float, float, float]
    distance_m: float

    def apply(self, rgb: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        t = np.exp(-depth_m / np.float32(self.distance_m)).astype(np.float32)[:, None]
        return rgb * t + np.asarray(self.colour, np.float32)[None] * (1 - t)


@dataclass(frozen=True, eq=False)
class Sky:
    """A vertical gradient from ``horizon`` to ``zenith`` with clouds on a plane at infinity.

    Attributes:
        up: (3,) world up in the rig frame.
        clouds: (h, w) float32 cloud density in [0, 1], tiled over the cloud plane.
        cloud_scale: density texels per unit of the cloud plane (the plane is at height 1).
    """

    up: tuple[float, float, float]
    zenith: tuple[float, float, float]
    horizon: tuple[float, float, float]
    cloud_colour: tuple[float, float, float]
    clouds: np.ndarray
    cloud_scale: float

    def colour(self, dirs: np.ndarray) -> np.ndarray:
        """(N, 3) RGB for (N, 3) unit viewing directions."""
        up = np.asarray(self.up, np.float32)
        e = dirs @ up  # sine of the elevation
        t = np.sqrt(np.clip(e, 0, 1))[:, None]
        rgb = np.asarray(self.horizon, np.float32) * (1 - t) + np.asarray(self.zenith, np.float32) * t
        # Cloud-plane coordinates: the direction's horizontal part divided by its height.
        a1 = np.cross(up, [0.0, 0.0, 1.0]).astype(np.float32)
        a1 /= np.linalg.norm(a1)
        a2 = np.cross(a1, up).astype(np.float32)
        high = np.maximum(e, 0.02)
        cx = (dirs @ a1) / high * np.float32(self.cloud_scale)
        cz = (dirs @ a2) / high * np.float32(self.cloud_scale)
        h, w = self.clouds.shape
        dens = remap_points(self.clouds, np.mod(cx, 2 * w), np.mod(cz, 2 * h))[:, 0]
        # Clouds thin out towards the horizon, where the plane's texture would alias.
        dens *= np.clip((e - 0.02) / 0.15, 0, 1)
        return rgb * (1 - dens[:, None]) + np.asarray(self.cloud_colour, np.float32)[None] * dens[:, None]


def random_clouds(rng: np.random.Generator, cover: float, size: int = 128) -> np.ndarray:
    """(size, size) float32 soft cloud density with roughly ``cover`` of the sky clouded."""
    noise = np.zeros((size, size), np.float32)
    for octave, weight in ((4, 1.0), (8, 0.5), (16, 0.25), (32, 0.125)):
        small = rng.standard_normal((octave, octave)).astype(np.float32)
        noise += weight * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    noise = (noise - noise.mean()) / (noise.std() + 1e-6)
    thresh = np.quantile(noise, 1 - cover)
    return np.clip((noise - thresh) * 0.8, 0, 1).astype(np.float32)
