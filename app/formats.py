"""Every reader and writer of disparity, depth and point-cloud files, in one place.

Disparity maps are float32 (H, W) in wide pixels with NaN for invalid. The on-disk conventions:

* KITTI 16-bit PNG: uint16 = round(d * 256), 0 = invalid (so 0 < d < 256 px).
* ``.npy``: float32 as is, NaN kept.
* PFM: as SceneFlow and Middlebury use it: ``Pf`` header, little-endian scale < 0, rows bottom-to-top;
  non-finite values (Middlebury's ``inf``) read back as NaN.
* Colour PNG: a perceptual colormap (OpenCV's inferno; near = bright), no legend.
* PLY: a binary little-endian point cloud coloured by the wide image, from depth in metres and the
  wide camera's pinhole intrinsics.
"""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path
from typing import BinaryIO

import cv2
import numpy as np

KITTI_SCALE = 256.0
KITTI_MAX_DISPARITY = 65535 / KITTI_SCALE
_LARGE_MAP_PIXELS = 2_000_000


def _as_map(d: np.ndarray) -> np.ndarray:
    d = np.asarray(d, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"a disparity map is (H, W); got shape {d.shape}")
    return d


def _sink(target: str | Path | BinaryIO | None) -> tuple[BinaryIO, bool]:
    if target is None:
        return io.BytesIO(), True
    if isinstance(target, (str, Path)):
        return open(target, "wb"), False
    return target, False


def _finish(buf: BinaryIO, own: bool, close: bool) -> bytes | None:
    if own:
        return buf.getvalue()  # type: ignore[attr-defined]
    if close:
        buf.close()
    return None


def _source(src: str | Path | bytes | BinaryIO) -> bytes:
    if isinstance(src, (bytes, bytearray, memoryview)):
        return bytes(src)
    if isinstance(src, (str, Path)):
        return Path(src).read_bytes()
    return src.read()


# -- KITTI 16-bit PNG -----------------------------------------------------------------------------
def encode_kitti_png(disparity: np.ndarray) -> bytes:
    """KITTI's 16-bit PNG: uint16 = round(d * 256), 0 for NaN/<=0; values are clipped at 255.996 px."""
    d = _as_map(disparity)
    with np.errstate(invalid="ignore"):
        q = np.where(np.isfinite(d) & (d > 0), np.clip(np.rint(d * np.float32(KITTI_SCALE)), 1, 65535), 0)
    # A large map (an answer at phone size) is written with up-filtered rows at zlib level 1: its rows repeat
    # their neighbours, and a 12-MP map took 0.12 s and 2.2 MB, against OpenCV's defaults' 0.20 s and 3.6 MB.
    # At 1242x375 the defaults were the faster (9 against 11 ms). The pixels are the same either way.
    params = [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP, cv2.IMWRITE_PNG_COMPRESSION, 1] \
        if q.size > _LARGE_MAP_PIXELS else []
    ok, buf = cv2.imencode(".png", q.astype(np.uint16), params)
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def decode_kitti_png(data: bytes) -> np.ndarray:
    """Inverse of :func:`encode_kitti_png`: float32 wide pixels, NaN where the PNG holds 0."""
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise ValueError("not a decodable PNG")
    if arr.dtype != np.uint16 or arr.ndim != 2:
        raise ValueError(f"a KITTI disparity PNG is single-channel 16-bit; got {arr.dtype} with shape {arr.shape}")
    d = arr.astype(np.float32) / KITTI_SCALE
    d[arr == 0] = np.nan
    return d


def write_kitti_png(path: str | Path, disparity: np.ndarray) -> None:
    Path(path).write_bytes(encode_kitti_png(disparity))


def read_kitti_png(path: str | Path) -> np.ndarray:
    return decode_kitti_png(Path(path).read_bytes())


# -- .npy -----------------------------------------------------------------------------------------
def encode_npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(array, np.float32), allow_pickle=False)
    return buf.getvalue()


def decode_npy(data: bytes) -> np.ndarray:
    """A float (H, W) map from ``.npy`` bytes; pickled objects are refused."""
    arr = np.load(io.BytesIO(data), allow_pickle=False)
    if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"expected a numeric (H, W) array, got {arr.dtype} with shape {arr.shape}")
    return arr.astype(np.float32)


# -- .npz: several maps in one answer ------------------------------------------------------------
def encode_npz(maps: dict[str, np.ndarray]) -> bytes:
    """Float32 maps in one ``.npz`` (what ``np.load`` reads), one ``<name>.npy`` member each.

    Members are stored, not compressed, with plain (non-zip64) headers, so a browser can read them
    without a zip library (``app/static/js/npz.js``); the maps are noise-like floats that deflate barely
    shrinks anyway."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, values in maps.items():
            z.writestr(f"{name}.npy", encode_npy(values))
    return buf.getvalue()


def decode_npz(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


# -- PFM ------------------------------------------------------------------------------------------
_PFM_HEADER = re.compile(rb"^(P[fF])\s+(\d+)\s+(\d+)\s+(-?[0-9.eE+-]+)\s")


def encode_pfm(array: np.ndarray) -> bytes:
    """Single-channel PFM (``Pf``), little-endian, rows stored bottom-to-top as the format requires."""
    d = _as_map(array)
    h, w = d.shape
    header = f"Pf\n{w} {h}\n-1.0\n".encode("ascii")
    return header + np.ascontiguousarray(np.flipud(d)).astype("<f4").tobytes()


def decode_pfm(data: bytes) -> np.ndarray:
    """(H, W) float32 from PFM bytes (``Pf``, or the first channel of ``PF``); non-finite -> NaN."""
    m = _PFM_HEADER.match(data[:256])
    if not m:
        raise ValueError("not a PFM file: the header must be 'Pf' or 'PF', width, height and scale")
    kind, w, h, scale = m.group(1), int(m.group(2)), int(m.group(3)), float(m.group(4))
    channels = 3 if kind == b"PF" else 1
    body = data[m.end():]
    need = w * h * channels * 4
    if len(body) < need:
        raise ValueError(f"PFM is truncated: {len(body)} bytes of pixel data, {need} expected")
    arr = np.frombuffer(body[:need], "<f4" if scale < 0 else ">f4").reshape(h, w, channels)[..., 0]
    arr = np.flipud(arr).astype(np.float32)
    arr[~np.isfinite(arr)] = np.nan
    return arr


def write_pfm(path: str | Path, array: np.ndarray) -> None:
    Path(path).write_bytes(encode_pfm(array))


def read_pfm(path: str | Path) -> np.ndarray:
    return decode_pfm(Path(path).read_bytes())


# -- colour ---------------------------------------------------------------------------------------
def colorize(values: np.ndarray, vmin: float | None = None, vmax: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB: inferno colormap of ``values`` between vmin and vmax (robust percentiles by
    default); invalid pixels are black."""
    d = _as_map(values)
    valid = np.isfinite(d)
    if not valid.any():
        return np.zeros(d.shape + (3,), np.uint8)
    lo = float(np.percentile(d[valid], 1)) if vmin is None else float(vmin)
    hi = float(np.percentile(d[valid], 99)) if vmax is None else float(vmax)
    hi = hi if hi > lo else lo + 1e-6
    t = np.clip((np.where(valid, d, lo) - lo) / (hi - lo), 0, 1)
    bgr = cv2.applyColorMap((t * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    rgb[~valid] = 0
    return rgb


def encode_png_rgb(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def encode_jpeg_rgb(image: np.ndarray, quality: int = 92) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def encode_color_png(values: np.ndarray, vmin: float | None = None, vmax: float | None = None) -> bytes:
    return encode_png_rgb(colorize(values, vmin, vmax))


# -- PLY ------------------------------------------------------------------------------------------
def depth_to_points(depth_m: np.ndarray, image: np.ndarray, focal_px: float,
                    principal_xy: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Back-project valid depth pixels through the wide camera's pinhole model.

    Returns (N, 3) float32 XYZ in metres (x right, y down, z forward) and (N, 3) uint8 RGB.
    """
    z = _as_map(depth_m)
    h, w = z.shape
    cx, cy = principal_xy if principal_xy is not None else ((w - 1) / 2.0, (h - 1) / 2.0)
    valid = np.isfinite(z) & (z > 0)
    ys, xs = np.nonzero(valid)
    zz = z[valid]
    pts = np.stack([(xs - cx) * zz / focal_px, (ys - cy) * zz / focal_px, zz], axis=1).astype(np.float32)
    return pts, np.asarray(image)[valid].astype(np.uint8)


def encode_ply(points: np.ndarray, colors: np.ndarray) -> bytes:
    """Binary little-endian PLY with float x, y, z and uchar red, green, blue per vertex."""
    n = len(points)
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {n}\n"
              "property float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n").encode("ascii")
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    rec["r"], rec["g"], rec["b"] = colors[:, 0], colors[:, 1], colors[:, 2]
    return header + rec.tobytes()


def decode_ply(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Reads what :func:`encode_ply` writes: (N, 3) float32 points and (N, 3) uint8 colours."""
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise ValueError("not a PLY file")
    m = re.search(rb"element vertex (\d+)", data[:end])
    if not m or b"binary_little_endian" not in data[:end]:
        raise ValueError("only binary little-endian vertex PLY files are supported")
    n = int(m.group(1))
    rec = np.frombuffer(data[end + len(b"end_header\n"):], count=n,
                        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=1)
    cols = np.stack([rec["r"], rec["g"], rec["b"]], axis=1)
    return pts, cols


# -- dispatch by name -----------------------------------------------------------------------------
MAP_FORMATS = ("png16", "npy", "pfm", "color")
BUNDLE_FORMAT = "npz"  # the requested map and the confidence in one answer
MEDIA_TYPES = {"png16": "image/png", "npy": "application/x-npy", "npz": "application/x-npz", "pfm": "application/x-pfm",
               "color": "image/png", "ply": "application/x-ply", "json": "application/json",
               "jpeg": "image/jpeg", "png": "image/png"}
EXTENSIONS = {"png16": ".png", "npy": ".npy", "npz": ".npz", "pfm": ".pfm", "color": ".png", "ply": ".ply"}


def encode_map(values: np.ndarray, fmt: str) -> bytes:
    """A disparity (or depth, or confidence) map in one of :data:`MAP_FORMATS`.

    ``png16`` quantises at 1/256 and holds values below 256; depth in metres and confidence in [0, 1]
    are better sent as ``npy`` or ``pfm``.
    """
    if fmt == "png16":
        return encode_kitti_png(values)
    if fmt == "npy":
        return encode_npy(values)
    if fmt == "pfm":
        return encode_pfm(values)
    if fmt == "color":
        return encode_color_png(values)
    raise ValueError(f"unknown map format {fmt!r}; use one of {', '.join(MAP_FORMATS)}")


def format_from_path(path: str | Path) -> str:
    """The map format a file name implies: .npy, .pfm, .ply, and .png as KITTI 16-bit."""
    ext = Path(path).suffix.lower()
    by_ext = {".npy": "npy", ".pfm": "pfm", ".ply": "ply", ".png": "png16"}
    if ext not in by_ext:
        raise ValueError(f"cannot tell the format from {str(path)!r}; use .png, .npy, .pfm or .ply, or say --format")
    return by_ext[ext]


def decode_disparity_upload(data: bytes) -> np.ndarray:
    """A precomputed disparity sent back by a client: ``.npy`` or KITTI 16-bit PNG, told by magic bytes."""
    if data[:6] == b"\x93NUMPY":
        return decode_npy(data)
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return decode_kitti_png(data)
    if data[:2] in (b"Pf", b"PF"):
        return decode_pfm(data)
    raise ValueError("a disparity upload must be a .npy float array, a KITTI 16-bit PNG or a PFM")
