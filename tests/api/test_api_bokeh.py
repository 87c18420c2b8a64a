"""POST /v1/bokeh: from a tele image, and from a disparity the client kept (npy or KITTI PNG)."""

from __future__ import annotations


import cv2
import numpy as np
import pytest

from app.formats import encode_kitti_png, encode_npy
from helpers import assert_problem, files

pytestmark = pytest.mark.anyio


def rgb(body: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def two_planes(hw) -> np.ndarray:
    """Left half near (8 px), right half far (1 px)."""
    d = np.ones(hw, np.float32)
    d[:, : hw[1] // 2] = 8.0
    return d


async def test_bokeh_from_tele(tiny, pair):
    r = await tiny.post("/v1/bokeh?focus_x=128&focus_y=48&mode=prop&stereo=classical", files=files(pair))
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "image/jpeg"
    assert r.headers["content-disposition"] == 'inline; filename="bokeh.jpg"'
    assert r.headers["x-fusion-mode"] == "prop" and r.headers["x-disparity-source"] == "computed"
    assert "render;dur=" in r.headers["server-timing"]
    assert rgb(r.content).shape == pair.wide.shape


async def test_bokeh_from_uploaded_disparity_blurs_only_off_focus(tiny, pair):
    H, W = pair.wide.shape[:2]
    d = two_planes((H, W))
    for upload in (encode_npy(d), encode_kitti_png(d)):
        r = await tiny.post(f"/v1/bokeh?focus_x={W // 4}&focus_y={H // 2}&format=png&strength=1&max_radius=8",
                            files=files(wide=pair.png("wide"), disparity=upload))
        assert r.status_code == 200, r.text
        assert r.headers["content-type"] == "image/png"
        assert r.headers["x-disparity-source"] == "upload"
        assert "x-fusion-mode" not in r.headers
        out = rgb(r.content).astype(np.float32)
        src = pair.wide.astype(np.float32)
        inner = slice(8, H - 8)
        near_err = np.abs(out[inner, 8:W // 2 - 16] - src[inner, 8:W // 2 - 16]).mean()
        far_err = np.abs(out[inner, W // 2 + 16:W - 8] - src[inner, W // 2 + 16:W - 8]).mean()
        # The focused (near) half stays sharp, the far half is blurred (texture is lost).
        assert near_err < 3 and far_err > 4 * near_err + 3, (near_err, far_err)


async def test_bokeh_refocus_with_a_disparity_from_the_disparity_endpoint(tiny, pair):
    disp = await tiny.post("/v1/disparity?mode=prop&stereo=classical&format=png16", files=files(pair))
    assert disp.status_code == 200
    r = await tiny.post("/v1/bokeh?focus_x=10&focus_y=10", files=files(wide=pair.png("wide"),
                                                                         disparity=disp.content))
    assert r.status_code == 200, r.text
    assert rgb(r.content).shape == pair.wide.shape


@pytest.mark.parametrize("query,needle", [
    ("focus_x=256&focus_y=10", "off the image"),
    ("focus_x=-1&focus_y=10", "off the image"),
    ("focus_x=10&focus_y=96", "off the image"),
    ("focus_x=nan&focus_y=10", "finite"),
    ("focus_x=10&focus_y=10&strength=nan", "strength"),
    ("focus_x=10&focus_y=10&strength=-0.5", "strength"),
    ("focus_x=10&focus_y=10&max_radius=-1", "max_radius"),
    ("focus_x=10&focus_y=10&max_radius=1e9", "max_radius"),
])
async def test_bad_focus_and_numbers(tiny, pair, query, needle):
    r = await tiny.post(f"/v1/bokeh?{query}&mode=prop&stereo=classical", files=files(pair))
    assert_problem(r, 422, needle)


async def test_focus_is_required(tiny, pair):
    r = await tiny.post("/v1/bokeh?focus_x=10", files=files(pair))
    body = assert_problem(r, 422, "focus_y")
    assert any(e["loc"] == ["query", "focus_y"] for e in body["errors"])


async def test_tele_or_disparity_exactly_one(tiny, pair):
    r = await tiny.post("/v1/bokeh?focus_x=10&focus_y=10", files=files(wide=pair.png("wide")))
    assert_problem(r, 422, "either")
    d = encode_npy(np.ones(pair.wide.shape[:2], np.float32))
    r = await tiny.post("/v1/bokeh?focus_x=10&focus_y=10", files=files(pair, disparity=d))
    assert_problem(r, 422, "not both")


@pytest.mark.parametrize("payload,needle", [
    (b"hello, not a map", "npy"),
    (b"\x93NUMPY\x01\x00garbage", ".npy"),
    ("rgb_png", "16-bit"),
    ("npy_3d", "(H, W)"),
    ("npy_truncated", "cannot be decoded"),
    ("negative", "negative"),
])
async def test_malformed_disparity(tiny, pair, payload, needle):
    hw = pair.wide.shape[:2]
    if payload == "rgb_png":
        payload = pair.png("wide")
    elif payload == "npy_3d":
        payload = encode_npy(np.ones(hw + (2,), np.float32))
    elif payload == "npy_truncated":
        payload = encode_npy(np.ones(hw, np.float32))[:-100]
    elif payload == "negative":
        payload = encode_npy(-np.ones(hw, np.float32))
    r = await tiny.post("/v1/bokeh?focus_x=10&focus_y=10", files=files(wide=pair.png("wide"), disparity=payload))
    assert_problem(r, 422, needle)


async def test_disparity_of_another_size(tiny, pair):
    d = encode_npy(np.ones((50, 60), np.float32))
    r = await tiny.post("/v1/bokeh?focus_x=10&focus_y=10", files=files(wide=pair.png("wide"), disparity=d))
    assert_problem(r, 422, "60x50", "same size")


async def test_unknown_bokeh_format(tiny, pair):
    r = await tiny.post("/v1/bokeh?focus_x=10&focus_y=10&format=gif", files=files(pair))
    body = assert_problem(r, 422, "format")
    assert "'jpeg'" in body["detail"] and "'png'" in body["detail"]
