"""Upload decoding (app.imaging): header probes, decoding, and their refusals, without HTTP."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.errors import InvalidInput, PayloadTooLarge, UnsupportedMedia
from app.formats import encode_kitti_png, encode_npy, encode_pfm
from app.imaging import decode_disparity, decode_image, probe_disparity, probe_image
from test_api_errors import bomb_jpeg, bomb_png


def enc(img, ext, *params):
    ok, buf = cv2.imencode(ext, img, list(params))
    assert ok
    return buf.tobytes()


@pytest.fixture(scope="module")
def rgb():
    rng = np.random.default_rng(1)
    return rng.integers(0, 256, size=(37, 53, 3), dtype=np.uint8)


def test_png_probe_and_decode_round_trip(rgb):
    data = enc(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), ".png")
    info = probe_image(data)
    assert (info.kind, info.width, info.height) == ("png", 53, 37)
    assert np.array_equal(decode_image(data), rgb)


@pytest.mark.parametrize("progressive", [0, 1])
def test_jpeg_probe_baseline_and_progressive(rgb, progressive):
    rgb = cv2.resize(rgb[:4, :6], (53, 37), interpolation=cv2.INTER_LINEAR)  # smooth: JPEG keeps it well
    data = enc(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), ".jpg", cv2.IMWRITE_JPEG_PROGRESSIVE, progressive)
    info = probe_image(data)
    assert (info.kind, info.width, info.height) == ("jpeg", 53, 37)
    out = decode_image(data)
    assert out.shape == rgb.shape and np.abs(out.astype(int) - rgb).mean() < 6


def _pillow_rgb(data: bytes) -> np.ndarray:
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data)) as img:
        return np.asarray(img.convert("RGB"))


@pytest.mark.parametrize("grey", [False, True])
@pytest.mark.parametrize("progressive", [0, 1])
def test_jpeg_decodes_to_the_pixels_pillow_gives(progressive, grey):
    """OpenCV decodes JPEGs (faster at 12 MP); it is the same libjpeg-turbo as Pillow, pixel for pixel."""
    rng = np.random.default_rng(2)
    img = cv2.resize(rng.integers(0, 256, (30, 40, 3), dtype=np.uint8), (160, 120), interpolation=cv2.INTER_CUBIC)
    img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if grey else img
    data = enc(img, ".jpg", cv2.IMWRITE_JPEG_PROGRESSIVE, progressive)
    assert np.array_equal(decode_image(data), _pillow_rgb(data))
    # a file with bytes after its end (a phone's motion photo appends a video) still decodes
    assert np.array_equal(decode_image(data + b"\x00\x00ftypmp42 a trailer"), _pillow_rgb(data))


def test_a_reduced_jpeg_decode_is_the_smallest_scale_at_least_as_large_as_asked():
    img = cv2.resize(np.random.default_rng(3).integers(0, 256, (30, 40, 3), dtype=np.uint8), (400, 300))
    data = enc(img, ".jpg")
    assert decode_image(data, min_hw=(70, 90)).shape == (75, 100, 3)    # 1/4: 1/8 would be 38 x 50
    assert decode_image(data, min_hw=(76, 90)).shape == (150, 200, 3)   # 1/2
    assert decode_image(data, min_hw=(200, 300)).shape == (300, 400, 3)
    assert decode_image(enc(img, ".png"), min_hw=(70, 90)).shape == (300, 400, 3)  # a PNG: always all of it
    with pytest.raises(InvalidInput, match="truncated"):
        decode_image(data[: len(data) // 2], min_hw=(70, 90))


@pytest.mark.parametrize("img", [np.full((9, 11), 200, np.uint8), np.full((9, 11, 4), 200, np.uint8),
                                 np.full((9, 11), 51400, np.uint16)])
def test_grey_alpha_and_16_bit_become_rgb(img):
    out = decode_image(enc(img, ".png"))
    assert out.shape == (9, 11, 3) and out.dtype == np.uint8 and (out == 200).all()


def test_refusals():
    with pytest.raises(PayloadTooLarge):
        probe_image(bomb_png(), max_pixels=10_000)
    with pytest.raises(PayloadTooLarge):
        probe_image(bomb_jpeg(), max_pixels=10_000)
    with pytest.raises(UnsupportedMedia):
        probe_image(b"BM6\x00\x00\x00 a bitmap")
    with pytest.raises(InvalidInput, match="empty"):
        probe_image(b"")
    bad_crc = bytearray(bomb_png())
    bad_crc[20] ^= 1
    with pytest.raises(InvalidInput, match="checksum"):
        probe_image(bytes(bad_crc))
    with pytest.raises(InvalidInput, match="SOF"):
        probe_image(b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00\xff\xd9")


def test_disparity_formats():
    d = np.linspace(0.5, 100, 6 * 7, dtype=np.float32).reshape(6, 7)
    d[0, 0] = np.nan
    for data, tol in ((encode_npy(d), 0), (encode_kitti_png(d), 1 / 256), (encode_pfm(d), 0)):
        assert probe_disparity(data) == (6, 7)
        out = decode_disparity(data)
        assert np.isnan(out[0, 0]) and np.nanmax(np.abs(out - d)) <= tol + 1e-6
    with pytest.raises(PayloadTooLarge):
        probe_disparity(encode_npy(d), max_pixels=10)
    import io

    buf = io.BytesIO()
    np.save(buf, np.zeros((3, 3), complex))
    with pytest.raises(InvalidInput, match="dtype"):
        probe_disparity(buf.getvalue())
