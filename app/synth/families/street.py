"""Street: a road seen from a car's roof (~1.65 m), facades receding on both sides, cars, poles, trees
and pedestrians of realistic sizes, sky with clouds and haze; KITTI-like camera (375 x 1242).

Monocular cues: the ground plane's perspective, objects standing on it (size and height in the image
fall with distance), converging facade lines, texture gradients and atmospheric haze.

Camera: f = 721 px at 1242 px width (scaled with the width), B = 0.54 m, as KITTI; the nearest
objects are placed ~2.2-3 m away, so disparities reach ~130-180 px at full width.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from app.synth.environment import Fog, Lighting, Sky, random_clouds
from app.synth.materials import LaneMarks, WindowGrid, photo_material
from app.synth.scene import CameraPose, Scene, unit, world_to_rig
from app.synth.surfaces import Surface, box, quad, rotation_matrix
from app.synth.textures import TextureLibrary

DEFAULT_HW = (375, 1242)
KITTI_FOCAL_PER_WIDTH = 721.0 / 1242.0
KITTI_BASELINE_M = 0.54


def _paint(rng, library, colour=None):
    """Car paint or clothes: a photo flattened to low contrast and strongly tinted."""
    if colour is None:
        colour = rng.uniform(0.05, 1.0, 3) if rng.random() < 0.7 else np.full(3, rng.uniform(0.05, 0.95))
    return photo_material(rng, library, ("scenery", "asphalt", "object"), (0.8, 3.0), tint=colour,
                          brightness=(0.8, 1.1), contrast=(0.15, 0.35))


def _glass(rng, library):
    return photo_material(rng, library, ("scenery",), (1.0, 4.0), tint=(0.25, 0.3, 0.36),
                          brightness=(0.5, 1.0), contrast=(0.3, 0.6))


def _car(rng, library, x, z, yaw, length, width) -> list[Surface]:
    R = rotation_matrix(yaw)
    body_h = rng.uniform(0.5, 0.7)
    clearance = 0.3
    paint = _paint(rng, library)
    tyre = photo_material(rng, library, ("asphalt",), (0.5, 1.0), tint=(0.08, 0.08, 0.08), contrast=(0.3, 0.6))
    base = np.array([x, 0.0, z])
    out = box(base + R @ [0, clearance + body_h / 2, 0], (width, body_h, length), paint, R)
    cab_h, cab_l = rng.uniform(0.4, 0.55), length * rng.uniform(0.45, 0.6)
    cab_z = rng.uniform(-0.15, 0.05) * length
    out += box(base + R @ [0, clearance + body_h + cab_h / 2, cab_z], (width * 0.9, cab_h, cab_l),
               {"default": _glass(rng, library), "+y": paint}, R)
    for sx in (-1, 1):
        for sz in (-1, 1):
            c = base + R @ [sx * (width / 2 - 0.12), 0.32, sz * (length / 2 - 0.75)]
            out += box(c, (0.24, 0.64, 0.64), tyre, R)
    return out


def _person(rng, library, x, z) -> list[Surface]:
    height = rng.uniform(1.5, 1.9)
    R = rotation_matrix(rng.uniform(-np.pi, np.pi))
    legs, torso = height * 0.47, height * 0.38
    skin = photo_material(rng, library, ("scenery", "object"), (0.5, 2.0), tint=rng.uniform([0.35, 0.25, 0.2], [0.9, 0.7, 0.6]),
                          contrast=(0.2, 0.4))
    out = box([x, legs / 2, z], (0.36, legs, 0.24), _paint(rng, library), R)
    out += box([x, legs + torso / 2, z], (0.46, torso, 0.26), _paint(rng, library), R)
    head = height - legs - torso
    out += box([x, legs + torso + head / 2, z], (0.2, head, 0.22), skin, R)
    return out


def _pole(rng, library, x, z, near=False) -> list[Surface]:
    metal = photo_material(rng, library, ("asphalt",), (1.0, 3.0), tint=np.full(3, rng.uniform(0.2, 0.6)),
                           contrast=(0.3, 0.7))
    h = rng.uniform(2.5, 4.0) if near else rng.uniform(3.5, 8.0)
    t = rng.uniform(0.1, 0.22)
    out = box([x, h / 2, z], (t, h, t), metal)
    if rng.random() < 0.5:  # a sign plate with a photo on it
        sign = photo_material(rng, library, ("object",), (0.6, 1.2), contrast=(0.9, 1.2))
        sh = rng.uniform(0.4, 0.9)
        out += box([x, h - sh / 2 - 0.1, z - 0.05], (rng.uniform(0.4, 0.9), sh, 0.04), sign)
    return out


def _tree(rng, library, x, z) -> list[Surface]:
    bark = photo_material(rng, library, ("asphalt", "brick"), (0.8, 2.0), tint=(0.35, 0.25, 0.18), contrast=(0.6, 1.0))
    leaves = photo_material(rng, library, ("foliage",), (1.0, 3.0), tint=rng.uniform([0.2, 0.45, 0.1], [0.4, 0.75, 0.3]))
    trunk_h = rng.uniform(1.8, 3.5)
    crown = rng.uniform(1.8, 4.0)
    R = rotation_matrix(rng.uniform(0, np.pi / 2))
    out = box([x, trunk_h / 2, z], (0.3, trunk_h, 0.3), bark, R)
    out += box([x, trunk_h + crown * 0.45, z], (crown, crown * 0.9, crown), leaves, R)
    return out


def _facade_materials(rng, library, height):
    """(plain, along_x, along_z) materials of a building: one wall photo; windows on the faces along
    x (whose u is the height) and along z (whose v is the height)."""
    tint = rng.uniform(0.5, 1.0, 3) if rng.random() < 0.6 else None
    wall = photo_material(rng, library, ("brick", "asphalt", "scenery"), (2.0, 6.0), tint=tint, contrast=(0.5, 1.0),
                          saturation=(0.15, 0.7))
    spacing = (rng.uniform(2.2, 4.5), rng.uniform(2.8, 3.6))
    size = (spacing[0] * rng.uniform(0.35, 0.7), spacing[1] * rng.uniform(0.4, 0.65))
    glass = tuple(float(c) for c in rng.uniform([0.08, 0.1, 0.12], [0.3, 0.34, 0.4]))
    mats = []
    for vertical in (0, 1):
        grid = WindowGrid(vertical, spacing, size, rng.uniform(0.4, 3.5), height - rng.uniform(0.5, 1.5), glass,
                          float(rng.uniform(0, spacing[0])))
        mats.append(replace(wall, pattern=grid)
                    if rng.random() < 0.85 else wall)
    return wall, mats[0], mats[1]


def _buildings(rng, library, side, x_face, z_end) -> list[Surface]:
    """A row of buildings along one side; ``side`` is -1 (left) or +1 (right)."""
    out = []
    z = -12.0
    while z < z_end:
        if rng.random() < 0.15:  # an alley or a gap between buildings
            z += rng.uniform(2.0, 9.0)
            continue
        width = rng.uniform(6.0, 26.0)
        height = rng.choice([rng.uniform(3.5, 8.0), rng.uniform(8.0, 18.0), rng.uniform(18.0, 35.0)], p=[0.3, 0.5, 0.2])
        depth = rng.uniform(8.0, 20.0)
        setback = 0.0 if rng.random() < 0.5 else rng.uniform(0.2, 3.0)
        # Faces along the road are +-x faces: their u is the height, so windows use vertical=0.
        wall, along_x, along_z = _facade_materials(rng, library, height)
        mats = {"+x": along_x, "-x": along_x, "+z": along_z, "-z": along_z, "+y": wall, "-y": None}
        cx = side * (x_face + setback + depth / 2)
        out += box([cx, height / 2, z + width / 2], (depth, height, width), mats)
        z += width
    return out


def build(rng: np.random.Generator, hw: tuple[int, int], library: TextureLibrary) -> Scene:
    H, W = hw
    focal = KITTI_FOCAL_PER_WIDTH * W
    road_w = rng.uniform(6.0, 14.0)
    walk_w = rng.uniform(1.5, 4.5)
    curb = rng.uniform(0.1, 0.18)
    length = rng.uniform(50.0, 220.0)
    cam_x = rng.uniform(-road_w / 4, road_w / 4)
    cam_h = rng.uniform(1.45, 1.8)
    pose = CameraPose((cam_x, cam_h, 0.0), yaw=rng.uniform(-0.12, 0.12), pitch=rng.uniform(-0.04, 0.05),
                      roll=rng.uniform(-0.015, 0.015))
    surfaces: list[Surface] = []

    # Ground: the road with markings, and land beyond it slightly lower so the road wins the z-test.
    marks = LaneMarks(road_w, rng.uniform(0.1, 0.18), rng.uniform(2.0, 4.0), rng.uniform(3.0, 8.0),
                      tuple(float(c) for c in np.full(3, rng.uniform(0.65, 0.9))))
    asphalt = photo_material(rng, library, ("asphalt",), (1.5, 6.0), tint=np.full(3, rng.uniform(0.3, 0.6)),
                             contrast=(0.4, 0.9), pattern=marks if rng.random() < 0.8 else None)
    surfaces.append(quad([-road_w / 2, 0.0, -15.0], [road_w, 0, 0], [0, 0, 3000.0], asphalt))
    land = photo_material(rng, library, ("asphalt", "foliage"), (3.0, 10.0), tint=rng.uniform(0.3, 0.7, 3))
    surfaces.append(quad([-800.0, -0.02, -15.0], [1600.0, 0, 0], [0, 0, 3000.0], land))

    walk = photo_material(rng, library, ("brick", "asphalt"), (1.0, 4.0), tint=np.full(3, rng.uniform(0.45, 0.85)),
                          contrast=(0.6, 1.0))
    for side in (-1, 1):
        surfaces += box([side * (road_w / 2 + walk_w / 2), curb / 2, length / 2], (walk_w, curb, length + 30), walk)
        surfaces += _buildings(rng, library, side, road_w / 2 + walk_w, length)

    if rng.random() < 0.6:  # the street ends at a row of buildings facing the camera
        x = -120.0
        while x < 120.0:
            w = rng.uniform(8.0, 30.0)
            h = rng.uniform(6.0, 40.0)
            _, _, facing = _facade_materials(rng, library, h)
            surfaces += box([x + w / 2, h / 2, length + 12.0], (w, h, 20.0), facing)
            x += w

    # Street furniture and traffic.
    for side in (-1, 1):
        z = rng.uniform(2.0, 12.0)
        while z < min(length, 90.0):
            kind = rng.choice(["car", "pole", "tree", "person", "none"], p=[0.35, 0.2, 0.2, 0.15, 0.1])
            if kind == "car":
                length_c, width_c = rng.uniform(3.8, 4.9), rng.uniform(1.65, 1.95)
                surfaces += _car(rng, library, side * (road_w / 2 - width_c / 2 - rng.uniform(0.1, 0.5)), z + length_c / 2,
                                 rng.uniform(-0.06, 0.06), length_c, width_c)
                z += length_c + rng.uniform(0.5, 6.0)
                continue
            if kind == "pole":
                surfaces += _pole(rng, library, side * (road_w / 2 + rng.uniform(0.3, 0.8)), z)
            elif kind == "tree":
                surfaces += _tree(rng, library, side * (road_w / 2 + rng.uniform(0.8, walk_w * 0.7 + 0.8)), z)
            elif kind == "person":
                surfaces += _person(rng, library, side * (road_w / 2 + rng.uniform(0.5, walk_w)), z)
            z += rng.uniform(3.0, 14.0)
    for _ in range(rng.integers(0, 4)):  # traffic ahead in the lanes
        lc, wc = rng.uniform(3.8, 4.9), rng.uniform(1.65, 1.95)
        lane = rng.uniform(-road_w / 2 + wc, road_w / 2 - wc)
        surfaces += _car(rng, library, lane, rng.uniform(6.0, 70.0), rng.uniform(-0.05, 0.05), lc, wc)
    for _ in range(rng.integers(0, 3)):  # pedestrians crossing
        surfaces += _person(rng, library, rng.uniform(-road_w / 2, road_w / 2), rng.uniform(4.0, 30.0))
    if rng.random() < 0.5:  # something close to the camera: the largest disparities
        x = cam_x + rng.choice([-1, 1]) * rng.uniform(1.2, 2.5)
        surfaces += _pole(rng, library, x, rng.uniform(2.2, 3.5), near=True)

    surfaces, R = world_to_rig(surfaces, pose)
    elev, azim = rng.uniform(0.3, 1.2), rng.uniform(-np.pi, np.pi)
    to_sun = R @ np.array([np.cos(elev) * np.sin(azim), np.sin(elev), np.cos(elev) * np.cos(azim)])
    overcast = rng.random() < 0.25
    sun_rgb = np.array([1.0, 0.95, 0.85]) * (rng.uniform(0.15, 0.3) if overcast else rng.uniform(0.5, 0.8))
    ambient = np.array([0.85, 0.9, 1.0]) * rng.uniform(0.4, 0.6)
    zenith = rng.uniform([0.2, 0.35, 0.6], [0.45, 0.6, 0.95]) if not overcast else np.full(3, rng.uniform(0.55, 0.8))
    horizon = np.clip(zenith + rng.uniform(0.2, 0.4), 0, 1)
    sky = Sky(unit(R @ [0, 1, 0]), tuple(zenith), tuple(horizon), tuple(np.full(3, rng.uniform(0.85, 1.0))),
              random_clouds(rng, rng.uniform(0.05, 0.7)), float(rng.uniform(20.0, 80.0)))
    return Scene(surfaces, focal, KITTI_BASELINE_M, Lighting(unit(to_sun), tuple(sun_rgb), tuple(ambient)),
                 Fog(tuple(horizon), float(rng.uniform(150.0, 900.0))), sky, meta={"camera_height_m": cam_h})
