"""Indoor: a room with floor, walls and ceiling, furniture standing on the floor, framed photos on the
walls and objects floating in mid-air (as in FlyingThings); SceneFlow-like size (540 x 960).

Monocular cues: the room's vanishing lines, furniture of familiar sizes resting on the floor, texture
gradients; the floating objects add the shape-agnostic matching SceneFlow is known for.

Camera: f = 0.9 W (a 58 degree horizontal FOV) and B = 0.2 m; objects come as close as ~1.1 m, so
disparities reach ~150 px at 960 px width. Every pixel sees a surface: the GT is dense.
"""

from __future__ import annotations

import numpy as np

from app.synth.environment import Lighting
from app.synth.materials import photo_material
from app.synth.scene import CameraPose, Scene, unit, world_to_rig
from app.synth.surfaces import Surface, box, quad, rotation_matrix
from app.synth.textures import TextureLibrary

DEFAULT_HW = (540, 960)
FOCAL_PER_WIDTH = 0.9
BASELINE_M = 0.2
NEAREST_M = 1.1


def _random_rotation(rng) -> np.ndarray:
    q = rng.standard_normal(4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _wood(rng, library):
    return photo_material(rng, library, ("scenery", "asphalt"), (0.6, 2.5),
                          tint=rng.uniform([0.45, 0.3, 0.15], [0.9, 0.65, 0.4]), contrast=(0.5, 1.0))


def _table(rng, library, x, z, yaw) -> list[Surface]:
    R = rotation_matrix(yaw)
    w, d, h = rng.uniform(0.8, 1.8), rng.uniform(0.6, 1.0), rng.uniform(0.7, 0.8)
    top = _wood(rng, library)
    base = np.array([x, 0.0, z])
    out = box(base + R @ [0, h - 0.02, 0], (w, 0.04, d), top, R)
    for sx in (-1, 1):
        for sz in (-1, 1):
            out += box(base + R @ [sx * (w / 2 - 0.05), (h - 0.04) / 2, sz * (d / 2 - 0.05)], (0.05, h - 0.04, 0.05), top, R)
    return out


def _sofa(rng, library, x, z, yaw) -> list[Surface]:
    R = rotation_matrix(yaw)
    fabric = photo_material(rng, library, ("scenery", "asphalt", "foliage"), (0.5, 2.0), tint=rng.uniform(0.2, 0.9, 3),
                            contrast=(0.3, 0.7))
    w, d = rng.uniform(1.5, 2.4), rng.uniform(0.8, 1.0)
    base = np.array([x, 0.0, z])
    out = box(base + R @ [0, 0.22, 0], (w, 0.44, d), fabric, R)
    out += box(base + R @ [0, 0.6, d / 2 - 0.1], (w, 0.5, 0.2), fabric, R)
    for sx in (-1, 1):
        out += box(base + R @ [sx * (w / 2 - 0.1), 0.32, 0], (0.2, 0.64, d), fabric, R)
    return out


def build(rng: np.random.Generator, hw: tuple[int, int], library: TextureLibrary) -> Scene:
    H, W = hw
    focal = FOCAL_PER_WIDTH * W
    rw, rd, rh = rng.uniform(3.5, 8.0), rng.uniform(4.0, 10.0), rng.uniform(2.4, 3.2)
    back = -rng.uniform(0.3, 1.0)  # the wall behind the camera
    cam_h = rng.uniform(1.1, 1.7)
    cam_x = rng.uniform(-rw / 4, rw / 4)
    pose = CameraPose((cam_x, cam_h, 0.0), yaw=rng.uniform(-0.35, 0.35), pitch=rng.uniform(-0.05, 0.22),
                      roll=rng.uniform(-0.03, 0.03))
    x0, x1 = -rw / 2, rw / 2
    floor = photo_material(rng, library, ("scenery", "brick", "asphalt"), (0.8, 3.0),
                           tint=rng.uniform([0.35, 0.25, 0.15], [0.95, 0.8, 0.65]), contrast=(0.5, 1.0))
    ceiling = photo_material(rng, library, ("asphalt",), (1.0, 4.0), tint=np.full(3, rng.uniform(0.75, 0.95)),
                             contrast=(0.1, 0.3))
    surfaces: list[Surface] = [
        quad([x0, 0.0, back], [rw, 0, 0], [0, 0, rd - back], floor),
        quad([x0, rh, back], [rw, 0, 0], [0, 0, rd - back], ceiling),
    ]
    # Walls: painted (a flat, tinted photo) or papered (a photo at full contrast).
    walls = [([x0, 0.0, rd], [rw, 0, 0]), ([x0, 0.0, back], [0, 0, rd - back]), ([x1, 0.0, back], [0, 0, rd - back]),
             ([x0, 0.0, back], [rw, 0, 0])]
    paint = rng.uniform(0.5, 1.0, 3)
    for origin, along in walls:
        papered = rng.random() < 0.3
        mat = photo_material(rng, library, ("scenery", "brick"), (1.0, 4.0) if papered else (2.0, 6.0),
                             tint=None if papered else paint, contrast=(0.6, 1.0) if papered else (0.05, 0.25))
        surfaces.append(quad(origin, along, [0, rh, 0], mat))
    # Framed photos on the side and far walls.
    for _ in range(rng.integers(1, 5)):
        fw, fh = rng.uniform(0.4, 1.4), rng.uniform(0.3, 1.0)
        wall = rng.integers(3)
        y = rng.uniform(1.0, rh - 0.3 - fh / 2)
        art = photo_material(rng, library, ("object", "scenery"), (fw, fw), contrast=(0.95, 1.1), brightness=(0.85, 1.1))
        frame = _wood(rng, library)
        if wall == 0:
            c, size = [rng.uniform(x0 + fw, x1 - fw), y, rd - 0.03], (fw, fh, 0.04)
        else:
            side = x0 if wall == 1 else x1
            c, size = [side - np.sign(side) * 0.03, y, rng.uniform(1.0, rd - fw)], (0.04, fh, fw)
        surfaces += box(c, size, {"default": frame, "-z": art, "+x": art, "-x": art})
    # Furniture on the floor, mostly along the walls.
    for _ in range(rng.integers(1, 5)):  # cabinets and shelves
        w, d, h = rng.uniform(0.5, 2.0), rng.uniform(0.35, 0.6), rng.uniform(0.5, 2.2)
        mat = _wood(rng, library) if rng.random() < 0.6 else photo_material(rng, library, ("scenery", "object"), (0.5, 2.0))
        if rng.random() < 0.5:
            c, size = [rng.uniform(x0 + w / 2, x1 - w / 2), h / 2, rd - d / 2], (w, h, d)
        else:
            side = x0 if rng.random() < 0.5 else x1
            c, size = [side - np.sign(side) * d / 2, h / 2, rng.uniform(1.5, rd - w / 2)], (d, h, w)
        surfaces += box(c, size, mat)
    for _ in range(rng.integers(0, 3)):
        surfaces += _table(rng, library, rng.uniform(x0 + 1, x1 - 1), rng.uniform(NEAREST_M + 0.8, rd - 1.0),
                           rng.uniform(-0.5, 0.5))
    if rng.random() < 0.4:
        surfaces += _sofa(rng, library, rng.uniform(x0 + 1.3, x1 - 1.3), rng.uniform(2.0, max(2.1, rd - 1.0)),
                          rng.uniform(-0.4, 0.4) + np.pi)
    if rng.random() < 0.5:  # a rug
        rug = photo_material(rng, library, ("scenery", "object"), (1.0, 3.0), contrast=(0.7, 1.0))
        surfaces += box([rng.uniform(x0 + 1, x1 - 1), 0.006, rng.uniform(1.5, rd - 1)],
                        (rng.uniform(1.0, 2.5), 0.012, rng.uniform(1.0, 2.5)), rug)
    # Floating objects in front of the camera, FlyingThings style.
    R_cam = rotation_matrix(pose.yaw, pose.pitch, pose.roll)
    for _ in range(rng.integers(2, 9)):
        size = rng.uniform(0.12, 0.7, 3)
        reach = float(np.linalg.norm(size)) / 2  # no corner comes nearer than NEAREST_M
        dist = rng.uniform(NEAREST_M + reach, max(NEAREST_M + reach + 0.2, rd - 0.5))
        ray = R_cam @ unit([rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), 1.0])
        c = np.asarray(pose.position) + np.asarray(ray) * dist
        c = np.clip(c, [x0 + 0.5, 0.4, NEAREST_M + reach], [x1 - 0.5, rh - 0.4, max(NEAREST_M + reach, rd - 0.4)])
        mat = photo_material(rng, library, (), (0.3, 1.5), contrast=(0.8, 1.2),
                             tint=None if rng.random() < 0.6 else rng.uniform(0.3, 1.0, 3))
        surfaces += box(c, size, mat, _random_rotation(rng))

    surfaces, R = world_to_rig(surfaces, pose)
    to_light = R @ np.array(unit([rng.uniform(-0.6, 0.6), 1.0, rng.uniform(-0.6, 0.6)]))
    warm = rng.uniform([0.9, 0.85, 0.75], [1.0, 1.0, 0.95])
    lighting = Lighting(unit(to_light), tuple(warm * rng.uniform(0.3, 0.5)), tuple(warm * rng.uniform(0.6, 0.8)))
    return Scene(surfaces, focal, BASELINE_M, lighting, None, None, meta={"room_m": (rw, rd, rh)})
