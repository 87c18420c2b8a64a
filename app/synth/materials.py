"""What a surface looks like at given parameters: textured photos, procedural patterns, photo layers.

Every material has ``colour(u, v, footprint) -> (N, 3) float32 RGB`` where (u, v) are the surface's
parameters (metres for quads and boxes, wide pixels for photo layers) and ``footprint`` is how many
parameter units one output pixel covers (it picks the mip level, so the tele view, seeing a surface
twice as magnified, samples twice finer texture).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.synth.surfaces import RankDomain
from app.synth.textures import MipPyramid, TextureLibrary, load_pyramid


def _soft_inside(dist_m: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
    """Coverage in [0, 1] of a region whose signed distance (positive inside) is ``dist_m``: a
    one-pixel ramp, so thin lines fade instead of aliasing when they get smaller than a pixel."""
    return np.clip(dist_m / np.maximum(footprint_m, 1e-6) + 0.5, 0.0, 1.0)


@dataclass(frozen=True)
class WindowGrid:
    """Rows of windows on a facade, in metres.

    ``vertical`` says which parameter is the height above the facade's bottom edge (0 = u, 1 = v);
    the other runs along the facade. Windows sit in cells of ``spacing`` (along, up) with ``size``,
    between ``bottom_m`` and ``top_m``; their glass brightness varies per window.
    """

    vertical: int
    spacing: tuple[float, float]
    size: tuple[float, float]
    bottom_m: float
    top_m: float
    glass: tuple[float, float, float]
    phase: float  # offset of the first column along the facade, metres

    def apply(self, u: np.ndarray, v: np.ndarray, footprint: np.ndarray, rgb: np.ndarray) -> np.ndarray:
        along, up = (v, u) if self.vertical == 0 else (u, v)
        sa, su = self.spacing
        wa, wu = self.size
        ca = np.floor((along - self.phase) / sa)
        cu = np.floor((up - self.bottom_m) / su)
        da = wa / 2 - np.abs((along - self.phase) - (ca + 0.5) * sa)
        du = wu / 2 - np.abs((up - self.bottom_m) - (cu + 0.5) * su)
        dist = np.minimum(np.minimum(da, du), np.minimum(up - self.bottom_m, self.top_m - up))
        alpha = _soft_inside(dist, footprint)[:, None]
        # A cheap integer hash gives each window its own brightness (curtains, reflections, lights).
        h = ((ca.astype(np.int64) * 73856093) ^ (cu.astype(np.int64) * 19349663)) & 1023
        bright = (0.55 + 0.9 * (h / 1023.0)).astype(np.float32)[:, None]
        glass = np.asarray(self.glass, np.float32)[None] * bright
        return rgb * (1 - alpha) + glass * alpha


@dataclass(frozen=True)
class LaneMarks:
    """White road markings: solid edge lines and a dashed centre line. ``u`` runs across the road
    (0 .. width_m), ``v`` along it, both in metres."""

    width_m: float
    line_m: float
    dash_m: float
    gap_m: float
    colour: tuple[float, float, float]

    def apply(self, u: np.ndarray, v: np.ndarray, footprint: np.ndarray, rgb: np.ndarray) -> np.ndarray:
        half = self.line_m / 2
        edge = np.maximum(half - np.abs(u - 0.35), half - np.abs(u - (self.width_m - 0.35)))
        period = self.dash_m + self.gap_m
        along = np.mod(v, period)
        dash = np.minimum(half - np.abs(u - self.width_m / 2),
                          np.minimum(along, self.dash_m - along))
        alpha = _soft_inside(np.maximum(edge, dash), footprint)[:, None]
        return rgb * (1 - alpha) + np.asarray(self.colour, np.float32)[None] * alpha


@dataclass(frozen=True, eq=False)
class TexturedMaterial:
    """A photo tiled over the surface.

    Attributes:
        texture: the photo's mip pyramid.
        texels_per_unit: level-0 texels per parameter unit (per metre for quads).
        offset: (x, y) texel offset of parameter (0, 0).
        gain: (3,) RGB multiplier (tint and brightness).
        contrast: 1 keeps the photo, < 1 flattens it towards its mean colour (paint, plastic).
        saturation: 1 keeps the photo's colours, 0 makes it grey (before the tint).
        pattern: an optional procedural overlay (windows, lane marks) in parameter units.
    """

    texture: MipPyramid
    texels_per_unit: float
    offset: tuple[float, float]
    gain: tuple[float, float, float]
    contrast: float = 1.0
    saturation: float = 1.0
    pattern: WindowGrid | LaneMarks | None = None

    def colour(self, u: np.ndarray, v: np.ndarray, footprint: np.ndarray) -> np.ndarray:
        s = self.texels_per_unit
        rgb = self.texture.sample(u * s + self.offset[0], v * s + self.offset[1], footprint * s)
        if self.contrast != 1.0:
            mean = self.texture.levels[-1].reshape(-1, 3).mean(0).astype(np.float32) / 255.0
            rgb = mean + (rgb - mean) * np.float32(self.contrast)
        if self.saturation != 1.0:
            grey = rgb.mean(axis=1, keepdims=True)
            rgb = grey + (rgb - grey) * np.float32(self.saturation)
        rgb *= np.asarray(self.gain, np.float32)
        if self.pattern is not None:
            rgb = self.pattern.apply(u, v, footprint, rgb)
        return rgb


@dataclass(frozen=True, eq=False)
class LayerMaterial:
    """A layer of a photo cut along segment boundaries (parameters are wide pixels).

    Where the layer's own segment is, it shows the photo, so the wide view reproduces the photo
    exactly. Where the layer continues behind nearer layers (hidden in the wide view, exposed in the
    tele view), it shows another photo colour-matched to this segment, as in "learning stereo from
    single images", so disoccluded areas carry plausible texture rather than a smear.

    Attributes:
        photo, fill: mip pyramids of the photo and of the fill image, both at the label grid's
            resolution (``grid.scale`` texels per wide pixel).
        grid: the label grid; ``labels`` (h, w) int holds its segment ids, ``label`` is this layer's.
        fill_gain, fill_offset: (3,) colour transfer of the fill image to this segment's statistics.
    """

    photo: MipPyramid
    fill: MipPyramid
    grid: RankDomain
    labels: np.ndarray
    label: int
    fill_gain: np.ndarray
    fill_offset: np.ndarray

    def colour(self, u: np.ndarray, v: np.ndarray, footprint: np.ndarray) -> np.ndarray:
        sx, sy = self.grid.scale
        _, ci, ri = self.grid.cells(u, v)
        own = self.labels[ri, ci] == self.label
        tx, ty, fp = (u + 0.5) * sx - 0.5, (v + 0.5) * sy - 0.5, footprint * np.sqrt(sx * sy)
        rgb = np.empty((u.shape[0], 3), np.float32)
        rgb[own] = self.photo.sample(tx[own], ty[own], fp[own])
        hidden = ~own
        if hidden.any():
            rgb[hidden] = self.fill.sample(tx[hidden], ty[hidden], fp[hidden]) * self.fill_gain + self.fill_offset
        return rgb


def photo_material(rng: np.random.Generator, library: TextureLibrary, roles: tuple[str, ...],
                   tile_m: tuple[float, float], tint: tuple[float, float, float] | None = None,
                   brightness: tuple[float, float] = (0.7, 1.15), contrast: tuple[float, float] = (0.7, 1.1),
                   saturation: tuple[float, float] = (1.0, 1.0),
                   pattern: WindowGrid | LaneMarks | None = None) -> TexturedMaterial:
    """A randomly picked and jittered photo material (domain randomisation).

    Args:
        roles: texture roles to pick from (see :class:`TextureLibrary`).
        tile_m: range of metres one photo tile covers (the texture scale).
        tint: base RGB colour; greyscale stone and foliage photos get their colour from it. Each
            channel is further jittered by +-10 %.
        brightness, contrast, saturation: uniform ranges.
    """
    key = library.pick(rng, *roles)
    pyr = load_pyramid(key)
    tile = rng.uniform(*tile_m)
    base = np.ones(3) if tint is None else np.asarray(tint, float)
    gain = base * rng.uniform(0.9, 1.1, 3) * rng.uniform(*brightness)
    h0, w0 = pyr.hw
    return TexturedMaterial(pyr, w0 / tile, (float(rng.uniform(0, 2 * w0)), float(rng.uniform(0, 2 * h0))),
                            tuple(float(g) for g in gain), float(rng.uniform(*contrast)),
                            float(rng.uniform(*saturation)), pattern)
