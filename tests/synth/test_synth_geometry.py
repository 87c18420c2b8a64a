"""Exactness of the synthetic cameras, the ray-plane rasteriser and the occlusion masks, on scenes whose
answer is known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from app.geometry import TeleWideRig
from app.synth.camera import rig_cameras
from app.synth.materials import TexturedMaterial
from app.synth.occlusion import occlusion_from_disparity, occlusion_from_right_view
from app.synth.raster import rasterize
from app.synth.render import render_view
from app.synth.scene import Scene
from app.synth.surfaces import box, quad
from app.synth.textures import MipPyramid

F_PX, B_M = 300.0, 0.5


def _noise_material(seed: int = 0) -> TexturedMaterial:
    img = np.random.default_rng(seed).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    return TexturedMaterial(MipPyramid.from_image(img), 40.0, (0.0, 0.0), (1.0, 1.0, 1.0))


def _wall(z: float, half: float = 50.0):
    """A fronto-parallel wall at depth z covering the whole view."""
    return quad([-half, -half, z], [2 * half, 0, 0], [0, 2 * half, 0], _noise_material())


@pytest.mark.parametrize("tele_rect, tele_hw", [(None, None), ((40, 10, 200, 58), None), ((40, 10, 200, 58), (30, 100))])
def test_tele_camera_sees_points_shifted_by_the_disparity_in_the_w_convention(tele_rect, tele_hw):
    rig = TeleWideRig.for_images((96, 320), tele_hw or (96, 320), 2.0, tele_rect)
    cams = rig_cameras(rig, F_PX, B_M)
    rng = np.random.default_rng(1)
    z = rng.uniform(1.0, 50.0, 200)
    pts = np.stack([rng.uniform(-0.3, 0.3, 200) * z, rng.uniform(-0.1, 0.1, 200) * z, z], 1)
    wide = cams.wide.project(pts)
    tele = cams.tele.project(pts)
    x0, y0, x1, y1 = rig.tele_rect
    th, tw = rig.tele_hw
    # Tele pixel centres map to wide coordinates as cv2.resize maps them (tele_to_wide_frame).
    x_w = x0 + (tele[:, 0] + 0.5) * (x1 - x0) / tw - 0.5
    y_w = y0 + (tele[:, 1] + 0.5) * (y1 - y0) / th - 0.5
    np.testing.assert_allclose(wide[:, 0] - x_w, F_PX * B_M / z, atol=1e-9)
    np.testing.assert_allclose(y_w, wide[:, 1], atol=1e-9)


def test_tele_focal_is_zoom_times_wide_focal_for_the_default_rig():
    cams = rig_cameras(TeleWideRig.centred((96, 320), 2.0), F_PX, B_M)
    assert cams.tele.fx == pytest.approx(2 * F_PX)
    assert cams.tele.centre == (B_M, 0.0, 0.0)


def test_fronto_parallel_wall_has_disparity_f_b_over_z_everywhere():
    rig = TeleWideRig.centred((64, 200), 2.0)
    cams = rig_cameras(rig, F_PX, B_M)
    r = rasterize([_wall(7.5)], cams.wide)
    assert (r.index == 0).all()
    np.testing.assert_allclose(r.inv_depth * F_PX * B_M, F_PX * B_M / 7.5, rtol=1e-5)


def test_slanted_plane_depth_matches_an_independent_ray_plane_intersection():
    cams = rig_cameras(TeleWideRig.centred((64, 200), 2.0), F_PX, B_M)
    # The plane through (0, 0, 6) spanned by a receding edge and a vertical edge.
    a, b = np.array([4.0, 0.0, 8.0]), np.array([0.0, 4.0, 0.0])
    origin = np.array([-2.0, -2.0, 2.0])
    r = rasterize([quad(origin, a, b, _noise_material())], cams.wide)
    n = np.cross(a, b)
    ys, xs = np.nonzero(r.index == 0)
    assert len(xs) > 1000
    rays = np.stack([(xs - cams.wide.cx) / F_PX, (ys - cams.wide.cy) / F_PX, np.ones(len(xs))], 1)
    z = (n @ origin) / (rays @ n)  # ray origin at the camera centre, ray z component 1
    np.testing.assert_allclose(r.inv_depth[ys, xs], 1.0 / z, rtol=1e-4)


def test_z_buffer_keeps_the_nearest_surface_and_culls_back_faces():
    cams = rig_cameras(TeleWideRig.centred((64, 200), 2.0), F_PX, B_M)
    surfaces = [_wall(10.0)] + box([0.0, 0.0, 4.0], (1.0, 1.0, 1.0), _noise_material(1))
    r = rasterize(surfaces, cams.wide)
    centre = r.index[32, 100]
    assert centre >= 1 and surfaces[centre].normal @ [0, 0, -1] > 0.99  # the box's face towards us
    assert r.inv_depth[32, 100] == pytest.approx(1 / 3.5, rel=1e-5)
    assert r.index[2, 2] == 0
    back = [k for k in range(1, len(surfaces)) if surfaces[k].normal @ [0, 0, 1] > 0.99]
    assert len(back) == 1 and r.views[back[0]] is None  # the box's far face is never even set up


def test_occlusion_is_the_background_strip_left_of_a_near_box():
    rig = TeleWideRig.centred((64, 200), 2.0)
    cams = rig_cameras(rig, F_PX, B_M)
    z_near, z_far = 4.0, 10.0
    surfaces = [_wall(z_far)] + box([0.0, 0.0, z_near + 0.5], (1.0, 1.0, 1.0), _noise_material(1))
    wide = rasterize(surfaces, cams.wide)
    disp = (wide.inv_depth * F_PX * B_M).astype(np.float32)
    pad = int(np.ceil(disp.max())) + 2
    cams = rig_cameras(rig, F_PX, B_M, pad_px=pad)
    right = rasterize(surfaces, cams.right)
    occ = occlusion_from_right_view(disp, (right.inv_depth * F_PX * B_M).astype(np.float32), pad)
    # The box's left edge is at x = cx - f * 0.5 / z_near; the right camera sees the wall behind it
    # shifted by d_far and the box by d_near, so a (d_near - d_far)-wide wall strip left of the box hides.
    left_edge = cams.wide.cx - F_PX * 0.5 / z_near
    strip = F_PX * B_M * (1 / z_near - 1 / z_far)
    row = occ[32]
    xs = np.flatnonzero(row)
    assert xs.min() == pytest.approx(left_edge - strip, abs=1.0)
    assert xs.max() == pytest.approx(left_edge, abs=1.0)
    assert len(xs) == pytest.approx(strip, abs=1.5)
    # The disparity-only estimate agrees on this dense GT up to the strip's sub-pixel end.
    assert (occlusion_from_disparity(disp) != occ).sum(axis=1).max() <= 1


def test_render_view_shows_sky_where_nothing_is_hit_and_textures_where_a_surface_is():
    cams = rig_cameras(TeleWideRig.centred((64, 200), 2.0), F_PX, B_M)
    scene = Scene([quad([-0.5, -0.5, 5.0], [1, 0, 0], [0, 1, 0], _noise_material())], F_PX, B_M,
                  background=(0.25, 0.5, 0.75))
    rgb, raster = render_view(scene, cams.wide)
    assert rgb.shape == (64, 200, 3)
    assert np.abs(rgb[raster.index < 0] - [0.25, 0.5, 0.75]).max() < 1e-6
    assert rgb[raster.index == 0].std() > 0.05  # the noise texture, not a flat colour
