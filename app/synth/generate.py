"""Synthetic tele-wide samples by seed: build a scene, render wide, tele and right views, derive GT.

A sample is a pure function of (seed, family, hw, zoom, tele rect, texture library): the same
arguments give a bit-identical sample. Scene and camera-difference randomness come from separate
streams, so switching the camera effects off leaves the scene unchanged.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from app.geometry import TeleWideRig
from app.synth.camera import rig_cameras
from app.synth.families import FAMILY_SPECS
from app.synth.occlusion import occlusion_from_right_view
from app.synth.raster import rasterize
from app.synth.render import render_view
from app.synth.sample import TeleWideSample
from app.synth.sensor import IDEAL, random_sensors
from app.synth.textures import TextureLibrary

FAMILIES: tuple[str, ...] = tuple(FAMILY_SPECS)

# Disjoint seed ranges: validation and test seeds are never drawn for training.
_SPLIT_BASE = {"train": 0, "val": 2_000_000_000, "test": 3_000_000_000}
_SPLIT_SIZE = 1_000_000_000


def split_seeds(split: str, n: int) -> list[int]:
    """The first ``n`` seeds of ``split`` ("train" | "val" | "test"); the ranges never overlap."""
    if split not in _SPLIT_BASE:
        raise ValueError(f"split must be one of {sorted(_SPLIT_BASE)}, got {split!r}")
    if not 0 <= n <= _SPLIT_SIZE:
        raise ValueError(f"n must be between 0 and {_SPLIT_SIZE}, got {n}")
    base = _SPLIT_BASE[split]
    return list(range(base, base + n))


def family_for_seed(seed: int, families: tuple[str, ...] = FAMILIES) -> str:
    """The family a mixed-family dataset uses for ``seed`` (round robin over consecutive seeds)."""
    if not families:
        raise ValueError("at least one family is needed")
    return families[seed % len(families)]


def make_sample(seed: int, family: str = "street", hw: tuple[int, int] | None = None, zoom: float = 2.0, *,
                tele_rect: tuple[int, int, int, int] | None = None, tele_hw: tuple[int, int] | None = None,
                camera_effects: bool = True, library: TextureLibrary | None = None) -> TeleWideSample:
    """A synthetic tele-wide sample with exact GT.

    Args:
        seed: any non-negative integer (see :func:`split_seeds`).
        family: one of :data:`FAMILIES`.
        hw: wide image (H, W); the family's default (KITTI or SceneFlow size) when None.
        zoom: tele zoom for the centred tele rect (ignored when ``tele_rect`` is given).
        tele_rect: an explicit, possibly off-centre tele rect (x0, y0, x1, y1) in wide pixels.
        tele_hw: tele image (h, w); the wide image's size by default (same sensor pixel count).
        camera_effects: False renders both views with an ideal sensor and no vertical misalignment
            (for geometry checks); the scene is the same either way.
        library: texture sources; built-in photos plus discovered wallpapers by default.
    Returns:
        A :class:`TeleWideSample` whose ``meta`` holds focal_px, baseline_m, tele_dy_px and family.
    """
    if family not in FAMILY_SPECS:
        raise ValueError(f"unknown family {family!r}; choose from {FAMILIES}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    spec = FAMILY_SPECS[family]
    hw = tuple(int(v) for v in (hw or spec.default_hw))
    rig = TeleWideRig.for_images(hw, tuple(tele_hw or hw), zoom, tele_rect)
    library = library or TextureLibrary.default()
    scene_ss, sensor_ss, noise_ss = np.random.SeedSequence([seed, zlib.crc32(family.encode())]).spawn(3)
    scene = spec.build(np.random.default_rng(scene_ss), hw, library)

    sensor_rng = np.random.default_rng(sensor_ss)
    wide_sensor, tele_sensor = random_sensors(sensor_rng)
    tele_dy = float(sensor_rng.uniform(-1.0, 1.0)) if sensor_rng.random() < 0.5 else 0.0
    if not camera_effects:
        wide_sensor, tele_sensor, tele_dy = IDEAL, IDEAL, 0.0

    fb = scene.focal_px * scene.baseline_m
    cams = rig_cameras(rig, scene.focal_px, scene.baseline_m, tele_dy)
    wide_raster = rasterize(scene.surfaces, cams.wide)
    disparity = np.where(wide_raster.index >= 0, wide_raster.inv_depth * np.float32(fb), np.nan).astype(np.float32)
    # The right view only needs to reach the matches x - d of every wide pixel.
    pad = int(math.ceil(np.nanmax(disparity, initial=0.0))) + 2
    cams = rig_cameras(rig, scene.focal_px, scene.baseline_m, tele_dy, pad_px=pad)
    right = rasterize(scene.surfaces, cams.right)
    right_disp = np.where(right.index >= 0, right.inv_depth * np.float32(fb), np.nan).astype(np.float32)
    occlusion = occlusion_from_right_view(disparity, right_disp, pad)

    wide_rgb, _ = render_view(scene, cams.wide, wide_raster)
    tele_rgb, _ = render_view(scene, cams.tele)
    noise_rng = np.random.default_rng(noise_ss)
    return TeleWideSample(
        wide=wide_sensor.apply(wide_rgb, noise_rng),
        tele=tele_sensor.apply(tele_rgb, noise_rng),
        disparity=disparity,
        occlusion=occlusion,
        rig=rig,
        name=f"{family}-{seed}",
        meta={"family": family, "seed": int(seed), "focal_px": float(scene.focal_px),
              "baseline_m": float(scene.baseline_m), "tele_dy_px": tele_dy, **scene.meta},
    )
