"""Upload decoding: tell what an upload is and how big it says it is, before decoding any pixel.

:func:`probe_image` reads only the PNG IHDR chunk or the JPEG SOF marker, so a small file that declares
a huge image (a decompression bomb) is refused with :class:`PayloadTooLarge` without allocating it.
:func:`decode_image` decodes to (H, W, 3) uint8 RGB and refuses truncated or corrupt files.
:func:`probe_disparity` and :func:`decode_disparity` do the same for precomputed disparity maps
(``.npy``, KITTI 16-bit PNG, PFM).

Everything raises domain errors: :class:`UnsupportedMedia` for something that is not a PNG/JPEG at
all, :class:`InvalidInput` for one that is but cannot be decoded, :class:`PayloadTooLarge` for too many
pixels.
"""

from __future__ import annotations

import ast
import io
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from app.errors import InvalidInput, PayloadTooLarge, UnsupportedMedia

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
JPEG_MAGIC = b"\xff\xd8\xff"
NPY_MAGIC = b"\x93NUMPY"

# JPEG start-of-frame markers (baseline, extended, progressive, lossless, ...); C4, C8 and CC are not SOF.
_SOF_MARKERS = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


@dataclass(frozen=True)
class ImageInfo:
    """What an image's header declares. kind: "png" or "jpeg"; width, height in pixels."""

    kind: str
    width: int
    height: int

    @property
    def hw(self) -> tuple[int, int]:
        return self.height, self.width


def _check_pixels(what: str, width: int, height: int, max_pixels: int) -> None:
    if width <= 0 or height <= 0:
        raise InvalidInput(f"{what} declares an empty image ({width}x{height})")
    if width * height > max_pixels:
        raise PayloadTooLarge(f"{what} declares {width}x{height} = {width * height} pixels, over the limit of "
                              f"{max_pixels} pixels; it was not decoded")


def _png_size(data: bytes, what: str) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from the IHDR chunk, which PNG requires to come first."""
    if len(data) < 33:
        raise InvalidInput(f"{what} is a truncated PNG ({len(data)} bytes)")
    length, ctype = struct.unpack(">I4s", data[8:16])
    if ctype != b"IHDR" or length != 13:
        raise InvalidInput(f"{what} is a corrupt PNG: its first chunk is not IHDR")
    if zlib.crc32(data[12:29]) != struct.unpack(">I", data[29:33])[0]:
        raise InvalidInput(f"{what} is a corrupt PNG: the IHDR checksum does not match")
    width, height, depth, colour = struct.unpack(">IIBB", data[16:26])
    return width, height, depth, colour


def _png_complete(data: bytes, what: str) -> None:
    """Walks the chunk headers (not their contents) and requires the file to reach IEND."""
    pos = 8
    while pos + 12 <= len(data):
        length, ctype = struct.unpack(">I4s", data[pos:pos + 8])
        pos += 12 + length
        if ctype == b"IEND":
            if pos <= len(data):
                return
            break
    raise InvalidInput(f"{what} is a truncated PNG: it ends before its IEND chunk")


def _jpeg_frame(data: bytes, what: str) -> tuple[int, int, int, int]:
    """(width, height, sample precision in bits, components) from the first SOF marker, skipping the
    segments before it by their lengths."""
    pos = 2
    n = len(data)
    while pos < n:
        if data[pos] != 0xFF:
            raise InvalidInput(f"{what} is a corrupt JPEG: expected a marker at byte {pos}")
        while pos < n and data[pos] == 0xFF:  # fill bytes
            pos += 1
        if pos >= n:
            break
        marker = data[pos]
        pos += 1
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # SOI, TEM, RSTn carry no length
            continue
        if marker == 0xD9:  # EOI before any frame
            break
        if pos + 2 > n:
            break
        (seg_len,) = struct.unpack(">H", data[pos:pos + 2])
        if seg_len < 2:
            raise InvalidInput(f"{what} is a corrupt JPEG: segment length {seg_len} at byte {pos}")
        if marker in _SOF_MARKERS:
            if pos + 8 > n:
                break
            precision, height, width, components = struct.unpack(">BHHB", data[pos + 2:pos + 8])
            return width, height, precision, components
        pos += seg_len
    raise InvalidInput(f"{what} is a truncated or corrupt JPEG: no frame header (SOF) found")


def probe_image(data: bytes, what: str = "the image", max_pixels: int | None = None) -> ImageInfo:
    """Kind and size from the header only; refuses non-PNG/JPEG data, corrupt headers and bombs."""
    if not data:
        raise InvalidInput(f"{what} is empty")
    if data.startswith(PNG_MAGIC):
        width, height, _, _ = _png_size(data, what)
        _png_complete(data, what)
        info = ImageInfo("png", width, height)
    elif data.startswith(JPEG_MAGIC):
        width, height, _, _ = _jpeg_frame(data, what)
        info = ImageInfo("jpeg", width, height)
    else:
        raise UnsupportedMedia(f"{what} is not a PNG or JPEG image (its first bytes are {data[:8]!r})")
    if max_pixels is not None:
        _check_pixels(what, info.width, info.height, max_pixels)
    elif info.width <= 0 or info.height <= 0:
        raise InvalidInput(f"{what} declares an empty image ({info.width}x{info.height})")
    return info


def decode_image(data: bytes, what: str = "the image", max_pixels: int | None = None,
                 min_hw: tuple[int, int] | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB. Grey and palette images are expanded, alpha is dropped, EXIF orientation is
    ignored (the rig is described in stored pixels). Truncated or corrupt data raises InvalidInput.

    ``min_hw`` = (h, w): the caller needs no more than that; a JPEG is then decoded at the smallest of the
    scales 1/2, 1/4 and 1/8 (libjpeg's reduced IDCT, a fraction of the full decode's time) whose image is
    still at least that large, and the result may be smaller than the header's size. None decodes it all.
    """
    info = probe_image(data, what, max_pixels)
    if info.kind == "jpeg":
        image = _decode_jpeg_opencv(data, info, what, min_hw)
        if image is not None:
            return image
    return _decode_pillow(data, info, what)


# OpenCV's JPEG decoder, at 1/1, 1/2, 1/4 and 1/8 of the size. It is the libjpeg-turbo Pillow uses here and
# gives the same pixels, in 0.13 s at 12 MP where Pillow takes 0.28 s (docs/working-resolution.md).
_OPENCV_JPEG_SCALES = ((8, "IMREAD_REDUCED_COLOR_8"), (4, "IMREAD_REDUCED_COLOR_4"),
                       (2, "IMREAD_REDUCED_COLOR_2"), (1, "IMREAD_COLOR"))
_JPEG_EOI = b"\xff\xd9"


def _decode_jpeg_opencv(data: bytes, info: ImageInfo, what: str,
                        min_hw: tuple[int, int] | None) -> np.ndarray | None:
    """A baseline 8-bit grey or YCbCr JPEG that ends with its EOI marker, decoded by OpenCV; None for any
    other JPEG (CMYK, 12-bit, or one that does not end where a complete file ends), which Pillow decodes
    or refuses with the reason: libjpeg only warns about a truncated scan, and OpenCV passes that on as a
    grey-filled image."""
    _, _, precision, components = _jpeg_frame(data, what)
    if precision != 8 or components not in (1, 3) or not data.rstrip(b"\x00").endswith(_JPEG_EOI):
        return None
    import cv2  # imported here: only workers decode pixels

    k, flag = next((k, f) for k, f in _OPENCV_JPEG_SCALES
                   if k == 1 or (min_hw is not None and -(-info.height // k) >= min_hw[0]
                                 and -(-info.width // k) >= min_hw[1]))
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), getattr(cv2, flag) | cv2.IMREAD_IGNORE_ORIENTATION)
    expected = (-(-info.height // k), -(-info.width // k))
    if bgr is None or bgr.shape[:2] != expected:
        got = "nothing" if bgr is None else f"{bgr.shape[1]}x{bgr.shape[0]}"
        raise InvalidInput(f"{what} is a corrupt JPEG: the header says {info.width}x{info.height}, the decoder "
                           f"gave {got} at 1/{k} scale")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _decode_pillow(data: bytes, info: ImageInfo, what: str) -> np.ndarray:
    from PIL import Image  # imported here: only workers decode pixels

    try:
        with Image.open(io.BytesIO(data), formats=["PNG", "JPEG"]) as img:
            if img.size != (info.width, info.height):
                raise InvalidInput(f"{what}: the header says {info.width}x{info.height}, the decoder "
                                   f"{img.size[0]}x{img.size[1]}")
            img.load()
            if img.mode != "RGB":
                if img.mode in ("I;16", "I;16B", "I"):  # 16-bit grey: keep the top 8 bits
                    arr = np.asarray(img, dtype=np.uint32)
                    grey = (arr >> 8).astype(np.uint8) if arr.max() > 255 else arr.astype(np.uint8)
                    return np.ascontiguousarray(np.repeat(grey[..., None], 3, axis=2))
                img = img.convert("RGB")
            return np.ascontiguousarray(np.asarray(img, dtype=np.uint8))
    except InvalidInput:
        raise
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        raise InvalidInput(f"{what} is a truncated or corrupt {info.kind.upper()}: {exc}") from None


# -- precomputed disparity maps ---------------------------------------------------------------------
def probe_disparity(data: bytes, what: str = "the disparity", max_pixels: int | None = None) -> tuple[int, int]:
    """(H, W) that a disparity upload declares (.npy header, KITTI PNG IHDR or PFM header)."""
    if data.startswith(NPY_MAGIC):
        try:
            buf = io.BytesIO(data)
            version = np.lib.format.read_magic(buf)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(buf)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(buf)
        except (ValueError, SyntaxError) as exc:
            raise InvalidInput(f"{what} is a corrupt .npy file: {exc}") from None
        if len(shape) != 2:
            raise InvalidInput(f"{what} must be an (H, W) array; the .npy holds shape {tuple(shape)}")
        if dtype.hasobject or dtype.kind not in "fiu":
            raise InvalidInput(f"{what} must hold numbers; the .npy holds dtype {dtype}")
        hw = (int(shape[0]), int(shape[1]))
    elif data.startswith(PNG_MAGIC):
        width, height, depth, colour = _png_size(data, what)
        _png_complete(data, what)
        if depth != 16 or colour != 0:
            raise InvalidInput(f"{what} must be a single-channel 16-bit KITTI PNG (value = disparity x 256); "
                               f"this PNG has bit depth {depth} and colour type {colour}")
        hw = (height, width)
    elif data[:2] in (b"Pf", b"PF"):
        head = data[:64].split(None, 4)
        try:
            hw = (int(head[2]), int(head[1]))
            ast.literal_eval(head[3].decode("ascii"))  # the scale must at least be a number
        except (IndexError, ValueError, SyntaxError, UnicodeDecodeError):
            raise InvalidInput(f"{what} is a PFM file with a malformed header") from None
    else:
        raise InvalidInput(f"{what} must be a .npy float array, a KITTI 16-bit PNG or a PFM file "
                           f"(its first bytes are {data[:8]!r})")
    if max_pixels is not None:
        _check_pixels(what, hw[1], hw[0], max_pixels)
    return hw


def decode_disparity(data: bytes, what: str = "the disparity", max_pixels: int | None = None) -> np.ndarray:
    """(H, W) float32 disparity in wide pixels, NaN = invalid; malformed data raises InvalidInput."""
    from app.formats import decode_disparity_upload

    hw = probe_disparity(data, what, max_pixels)
    try:
        disp = decode_disparity_upload(data)
    except (ValueError, EOFError, OSError) as exc:
        raise InvalidInput(f"{what} cannot be decoded: {exc}") from None
    if disp.shape != hw:
        raise InvalidInput(f"{what}: the header says {hw}, the data holds {disp.shape}")
    disp = disp.astype(np.float32, copy=False)
    disp[~np.isfinite(disp)] = np.nan
    if np.nanmin(disp, initial=0.0) < 0:
        raise InvalidInput(f"{what} holds negative disparities; disparities are >= 0 wide pixels (NaN = invalid)")
    return disp
