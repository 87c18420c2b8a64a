"""Round trips of every disparity/depth file format."""

import numpy as np
import pytest

from app import formats


@pytest.fixture
def disp():
    rng = np.random.default_rng(0)
    d = (rng.random((23, 41)) * 200 + 0.5).astype(np.float32)
    d[3, 4] = np.nan
    return d


def test_kitti_png_round_trip_within_1_over_256(disp, tmp_path):
    path = tmp_path / "d.png"
    formats.write_kitti_png(path, disp)
    back = formats.read_kitti_png(path)
    assert back.shape == disp.shape and np.isnan(back[3, 4])
    assert np.nanmax(np.abs(back - disp)) <= 1 / 512 + 1e-6
    raw = __import__("cv2").imread(str(path), -1)
    assert raw.dtype == np.uint16 and raw[3, 4] == 0 and raw[0, 0] == round(disp[0, 0] * 256)


def test_npy_and_pfm_round_trip_exactly(disp, tmp_path):
    assert np.array_equal(formats.decode_npy(formats.encode_npy(disp)), disp, equal_nan=True)
    formats.write_pfm(tmp_path / "d.pfm", disp)
    assert np.array_equal(formats.read_pfm(tmp_path / "d.pfm"), disp, equal_nan=True)


def test_npz_round_trips_and_keeps_the_plain_headers_the_demo_reads(disp):
    import struct
    import zipfile

    body = formats.encode_npz({"disparity": disp, "confidence": np.clip(disp / 200, 0, 1)})
    back = formats.decode_npz(body)
    assert set(back) == {"disparity", "confidence"}
    assert np.array_equal(back["disparity"], disp, equal_nan=True)
    # parseNpz (app/static/js/formats.js) walks the local headers: stored members, sizes in the header, no zip64 marker
    infos = zipfile.ZipFile(__import__("io").BytesIO(body)).infolist()
    assert all(i.compress_type == zipfile.ZIP_STORED and not i.flag_bits & 0x08 for i in infos)
    size = struct.unpack_from("<I", body, 18)[0]
    assert size == infos[0].file_size != 0xFFFFFFFF


def test_pfm_is_stored_bottom_to_top_and_inf_reads_as_nan():
    d = np.array([[1.0, 2.0], [3.0, np.inf]], np.float32)
    data = formats.encode_pfm(d)
    assert data.startswith(b"Pf\n2 2\n-1.0\n")
    body = np.frombuffer(data[len(b"Pf\n2 2\n-1.0\n"):], "<f4")
    assert body[0] == 3.0  # the first stored row is the image's last
    back = formats.decode_pfm(data)
    assert back[0, 1] == 2.0 and np.isnan(back[1, 1])


def test_truncated_pfm_and_pickled_npy_are_refused():
    with pytest.raises(ValueError, match="truncated"):
        formats.decode_pfm(formats.encode_pfm(np.ones((4, 4), np.float32))[:-3])
    import io
    buf = io.BytesIO()
    np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError):
        formats.decode_npy(buf.getvalue())


def test_colour_png_is_rgb_and_black_where_invalid(disp):
    import cv2
    img = cv2.imdecode(np.frombuffer(formats.encode_map(disp, "color"), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == disp.shape + (3,)
    assert (img[3, 4] == 0).all() and img.reshape(-1, 3).std(0).max() > 10


def test_ply_round_trip_from_depth():
    depth = np.array([[2.0, np.nan], [4.0, 8.0]], np.float32)
    image = np.arange(12, dtype=np.uint8).reshape(2, 2, 3)
    pts, cols = formats.depth_to_points(depth, image, focal_px=100.0)
    assert len(pts) == 3
    back_pts, back_cols = formats.decode_ply(formats.encode_ply(pts, cols))
    assert np.allclose(back_pts, pts) and np.array_equal(back_cols, cols)
    assert np.allclose(back_pts[:, 2], [2.0, 4.0, 8.0])
    # x of pixel (0, 0) is (0 - cx) * z / f with cx = 0.5
    assert back_pts[0, 0] == pytest.approx(-0.5 * 2.0 / 100.0)


def test_disparity_upload_is_told_by_magic_bytes(disp):
    for data in (formats.encode_npy(disp), formats.encode_kitti_png(disp), formats.encode_pfm(disp)):
        back = formats.decode_disparity_upload(data)
        assert back.shape == disp.shape
    with pytest.raises(ValueError, match="npy"):
        formats.decode_disparity_upload(b"hello world")


def test_format_from_path():
    assert formats.format_from_path("a/b.PNG") == "png16"
    assert formats.format_from_path("x.npy") == "npy" and formats.format_from_path("x.ply") == "ply"
    with pytest.raises(ValueError, match="format"):
        formats.format_from_path("x.tiff")
