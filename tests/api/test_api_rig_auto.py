"""rig=auto over HTTP: POST /disparity and /bokeh find a perturbed tele in a real pair (Middlebury
Motorcycle), report it in X-Tele-Rig and in format=json, answer from the rectified tele, and refuse an
estimate they cannot trust with a 422 that suggests tele_rect."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from app.evaluation.metrics import evaluate_map
from app.geometry.homography import map_centre_scale_rotation, map_rect_px
from app.geometry.tele_mapping import perturbed_map, render_tele
from app.formats import encode_png_rgb
from helpers import assert_problem, files

pytestmark = pytest.mark.anyio

# SGBM alone, so a wrong rig shows in the map; every route with the classical source needs no model.
SGBM = "mode=sm&stereo=classical"


@pytest.fixture(scope="module")
def moto():
    """Motorcycle with the tele scaled by 3 %, rolled by 0.6 deg and 8 px too high: (wide png, tele png,
    gt, nominal rig, true tele-to-wide map)."""
    from skimage.data import stereo_motorcycle

    from app.training.datasets import motorcycle_sample

    s = motorcycle_sample()
    H = perturbed_map(s.rig, 1.03, 0.6, -8.0)
    tele = render_tele(np.ascontiguousarray(stereo_motorcycle()[1]), H, s.rig.tele_hw)
    return encode_png_rgb(s.wide), encode_png_rgb(tele), s.disparity, s.rig, H


def _npy(body: bytes) -> np.ndarray:
    return np.load(io.BytesIO(body), allow_pickle=False)


async def test_rig_auto_finds_the_tele_and_says_where(empty, moto):
    wide, tele, gt, nominal, H = moto
    r = await empty.post(f"/v1/disparity?{SGBM}&rig=auto&format=npy", files=files(wide=wide, tele=tele))
    assert r.status_code == 200, r.text
    rig = json.loads(r.headers["x-tele-rig"])
    (cx, cy), s, rot = map_centre_scale_rotation(H, nominal.tele_hw)
    assert rig["source"] == "auto" and rig["model"] == "similarity" and rig["x_source"] == "nominal"
    assert rig["scale"] == pytest.approx(s, rel=0.002) and rig["rotation_deg"] == pytest.approx(rot, abs=0.05)
    true_rect = map_rect_px(H, nominal.tele_hw)
    assert abs(rig["rect_px"][1] - true_rect[1]) <= 1 and abs(rig["rect_px"][3] - true_rect[3]) <= 1
    assert rig["inliers"] >= 60 and rig["residual_px"] < 0.35 and len(rig["corners_px"]) == 4
    assert "rig;dur=" in r.headers["server-timing"]
    # the answer was computed on the rectified tele: SGBM finds the motorcycle where the nominal rig fails
    from app.geometry import TeleWideRig

    used = TeleWideRig.from_rect(nominal.wide_hw, tuple(rig["rect"]), tuple(rig["tele_hw"]))
    auto_d1 = evaluate_map(_npy(r.content), gt, used)["d1_cen"]
    r0 = await empty.post(f"/v1/disparity?{SGBM}&format=npy", files=files(wide=wide, tele=tele))
    assert json.loads(r0.headers["x-tele-rig"])["source"] == "centred"
    nominal_d1 = evaluate_map(_npy(r0.content), gt, nominal)["d1_cen"]
    assert auto_d1 < nominal_d1 - 20, (auto_d1, nominal_d1)


async def test_the_json_format_and_v1less_route_carry_the_same_rig(empty, moto):
    wide, tele, *_ = moto
    r = await empty.post(f"/disparity?{SGBM}&rig=auto&format=json", files=files(wide=wide, tele=tele))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["rig"] == json.loads(r.headers["x-tele-rig"]) and body["rig"]["source"] == "auto"


async def test_bokeh_with_rig_auto(empty, moto):
    wide, tele, *_ = moto
    r = await empty.post(f"/v1/bokeh?focus_x=300&focus_y=250&{SGBM}&rig=auto", files=files(wide=wide, tele=tele))
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "image/jpeg" and json.loads(r.headers["x-tele-rig"])["source"] == "auto"
    r = await empty.post("/bokeh?focus_x=300&focus_y=250&mode=prop&rig=auto", files=files(wide=wide, tele=tele))
    assert r.status_code == 200, r.text


async def test_an_explicit_rectangle_is_reported_as_such(empty, moto):
    wide, tele, _, nominal, _ = moto
    rect = ",".join(str(v) for v in nominal.tele_rect)
    r = await empty.post(f"/v1/disparity?{SGBM}&tele_rect={rect}&format=json", files=files(wide=wide, tele=tele))
    assert r.status_code == 200, r.text
    assert r.json()["rig"]["source"] == "rect" and r.json()["rig"]["rect"] == list(nominal.tele_rect)


async def test_an_unreliable_estimate_is_a_422_that_suggests_tele_rect(empty, moto):
    wide, tele, _, nominal, _ = moto
    flat = np.full((nominal.tele_hw[0], nominal.tele_hw[1], 3), 120, np.uint8)
    r = await empty.post(f"/v1/disparity?{SGBM}&rig=auto", files=files(wide=wide, tele=encode_png_rgb(flat)))
    assert_problem(r, 422, "rig=auto could not locate the tele", "textureless", "tele_rect")
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 255, (nominal.tele_hw[0], nominal.tele_hw[1], 3), dtype=np.uint8)
    r = await empty.post(f"/v1/bokeh?focus_x=3&focus_y=3&{SGBM}&rig=auto", files=files(wide=wide, tele=encode_png_rgb(noise)))
    assert_problem(r, 422, "rig=auto", "tele_rect")


@pytest.mark.parametrize("query, needle", [
    ("tele_x0=100", "needs rig=auto"),
    ("rig=auto&tele_x0=100&tele_rect=185,125,555,375", "not both"),
    ("rig=auto&tele_x0=-5", "tele_x0 must be"),
    ("rig=sideways", "rig"),
])
async def test_rig_options_that_cannot_work_are_refused(empty, moto, query, needle):
    wide, tele, *_ = moto
    r = await empty.post(f"/v1/disparity?{SGBM}&{query}", files=files(wide=wide, tele=tele))
    assert_problem(r, 422, needle)


async def test_a_calibrated_horizontal_offset_is_used(empty, moto):
    wide, tele, _, nominal, H = moto
    x0 = map_rect_px(H, nominal.tele_hw)[0]
    r = await empty.post(f"/v1/disparity?{SGBM}&rig=auto&tele_x0={x0:.3f}&format=json",
                         files=files(wide=wide, tele=tele))
    assert r.status_code == 200, r.text
    rig = r.json()["rig"]
    assert rig["x_source"] == "client" and rig["rect_px"][0] == pytest.approx(x0, abs=0.05)
