"""Bad input gets a clear 4xx problem+json, never a crash: missing, foreign, truncated and bomb
uploads, geometry that does not fit, unknown options."""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
import pytest

from app.inference.modes import FUSION_MODES
from helpers import ADMIN, assert_problem, files

pytestmark = pytest.mark.anyio

URL = "/v1/disparity?mode=sm&stereo=classical"


def png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def bomb_png(width: int = 100_000, height: int = 100_000) -> bytes:
    """A 70-byte PNG that declares width x height RGB pixels."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", zlib.compress(b"\x00" * 16))
            + png_chunk(b"IEND", b""))


def bomb_jpeg(width: int = 65_000, height: int = 65_000) -> bytes:
    """SOI, a baseline SOF0 declaring width x height, EOI."""
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 17, 8, height, width, 3) + b"\x01\x22\x00\x02\x11\x01\x03\x11\x01"
    return b"\xff\xd8" + b"\xff\xe0" + struct.pack(">H", 16) + b"JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00" \
        + sof + b"\xff\xd9"


async def test_missing_file(tiny, pair):
    r = await tiny.post(URL, files=files(wide=pair.png("wide")))
    body = assert_problem(r, 422, "tele")
    assert any(e["loc"] == ["body", "tele"] for e in body["errors"])
    r = await tiny.post(URL)
    body = assert_problem(r, 422)
    assert {tuple(e["loc"]) for e in body["errors"]} >= {("body", "wide"), ("body", "tele")}


async def test_not_an_image_is_415(tiny, pair):
    r = await tiny.post(URL, files=files(wide=b"GIF89a\x01\x00\x01\x00 not for us", tele=pair.png("tele")))
    assert_problem(r, 415, "wide image", "not a PNG or JPEG")
    r = await tiny.post(URL, files=files(wide=pair.png("wide"), tele=b"just some text"))
    assert_problem(r, 415, "tele image")


async def test_empty_upload(tiny, pair):
    r = await tiny.post(URL, files=files(wide=b"", tele=pair.png("tele")))
    assert_problem(r, 422, "empty")


@pytest.mark.parametrize("kind", ["png", "jpeg"])
async def test_truncated_image_is_422(tiny, pair, kind):
    good = pair.png("wide") if kind == "png" else pair.jpeg("wide")
    r = await tiny.post(URL, files=files(wide=good[: len(good) // 2], tele=good, kind=kind))
    assert_problem(r, 422, "truncated")


async def test_corrupt_png_data_is_422(tiny, pair):
    data = bytearray(pair.png("wide"))
    start = data.find(b"IDAT") + 4
    data[start + 100:start + 400] = bytes(300)  # damage compressed pixels; the chunk CRC no longer matches
    r = await tiny.post(URL, files=files(wide=bytes(data), tele=pair.png("tele")))
    assert_problem(r, 422, "corrupt")


@pytest.mark.parametrize("bomb", ["png", "jpeg", "real_png"])
async def test_decompression_bomb_is_413_before_decoding(tiny, pair, bomb):
    if bomb == "png":
        data = bomb_png()
    elif bomb == "jpeg":
        data = bomb_jpeg()
    else:  # a real, valid PNG: 25 Mpx of zeros compress to a few kB
        ok, buf = cv2.imencode(".png", np.zeros((5000, 5000), np.uint8))
        data = buf.tobytes()
    assert len(data) < 100_000
    r = await tiny.post(URL, files=files(wide=pair.png("wide"), tele=data, kind="png"))
    assert_problem(r, 413, "pixels", "limit")


@pytest.mark.parametrize("tele_hw", [(50, 50), (96, 200)])
async def test_sizes_that_do_not_fit_the_zoom(tiny, pair, tele_hw):
    tele = cv2.resize(pair.tele, (tele_hw[1], tele_hw[0]))
    r = await tiny.post(URL, files=files(wide=pair.png("wide"), tele=cv2.imencode(".png", tele)[1].tobytes()))
    assert_problem(r, 422, "aspect")


@pytest.mark.parametrize("query,needle", [
    ("tele_rect=0,0,300,100", "inside"),
    ("tele_rect=10,10,5,5", "x0 < x1"),
    ("tele_rect=1,2,3", "four integers"),
    ("tele_rect=a,b,c,d", "four integers"),
    ("zoom=0.5", "zoom"),
    ("zoom=nan", "zoom"),
])
async def test_bad_rig(tiny, pair, query, needle):
    r = await tiny.post(f"{URL}&{query}", files=files(pair))
    assert_problem(r, 422, needle)


async def test_unknown_options_list_the_allowed_values(tiny, pair):
    body = assert_problem(await tiny.post("/v1/disparity?mode=magic", files=files(pair)), 422, "mode")
    assert all(f"'{m}'" in body["detail"] for m in FUSION_MODES)
    body = assert_problem(await tiny.post("/v1/disparity?stereo=quantum", files=files(pair)), 422, "stereo")
    assert "'learned'" in body["detail"] and "'classical'" in body["detail"]
    body = assert_problem(await tiny.post("/v1/disparity?format=tiff", files=files(pair)), 422, "format")
    assert all(f"'{f}'" in body["detail"] for f in ("png16", "npy", "pfm", "color", "json"))
    body = assert_problem(await tiny.post("/v1/disparity?output=normals", files=files(pair)), 422, "output")
    assert "'depth'" in body["detail"]
    body = assert_problem(await tiny.post("/v1/disparity?zoom=big", files=files(pair)), 422, "zoom")


async def test_confidence_with_depth_is_refused(tiny, pair):
    r = await tiny.post(f"{URL}&confidence=true&output=depth&focal_px=1&baseline_m=1", files=files(pair))
    assert_problem(r, 422, "confidence")


async def test_problem_body_carries_instance_and_request_id(tiny, pair):
    r = await tiny.post("/v1/disparity?mode=magic", files=files(pair), headers={"X-Request-ID": "err-1"})
    body = assert_problem(r, 422)
    assert body["instance"] == "/v1/disparity" and body["request_id"] == "err-1"
    assert r.headers["x-request-id"] == "err-1"


# -- malformed bodies: 422 everywhere, like every other validation failure ------------------------------
@pytest.mark.parametrize("body", [b"\x80abc", b"\xff\xfe", b"\xc3\x28", b'{"mode": "prop"', b"not json", b"",
                                  b'["prop"]', b'{"mode": "prop", "extra": 1}'],
                         ids=["not-utf8", "bom-only", "bad-utf8-pair", "truncated", "not-json", "empty", "array",
                              "extra-field"])
async def test_malformed_json_body_is_422(tiny, body):
    r = await tiny.put("/v1/fusion-modes/default", content=body, headers={"content-type": "application/json", **ADMIN})
    problem = assert_problem(r, 422)
    assert problem["type"].endswith("/validation") and problem["errors"]
    assert problem["errors"][0]["loc"][0] == "body"


async def test_broken_multipart_body_is_422(tiny):
    r = await tiny.post("/v1/disparity", content=b"--XyZ\r\nthis is not multipart",
                        headers={"content-type": "multipart/form-data"})  # no boundary parameter
    problem = assert_problem(r, 422, "body")
    assert problem["type"].endswith("/validation")


async def test_default_mode_body_over_the_limit_is_413(tiny):
    r = await tiny.put("/v1/fusion-modes/default", content=b"{}",
                       headers={"content-type": "application/json", "content-length": str(10 ** 12)})
    assert_problem(r, 413, "limit")
