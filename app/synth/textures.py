"""Real photographs as textures: where they come from, mip pyramids, and filtered look-ups.

Sources, in a fixed order so that a seed picks the same photo on the same machine:

* ``skimage.data`` images that ship inside the package (the ones that need a download are skipped),
* ``sklearn.datasets.load_sample_images`` (china.jpg, flower.jpg),
* any JPEG wallpapers found under ``/usr/share/backgrounds`` and ``/usr/share/wallpapers``
  (discovered, never required: CI has none, and then only the built-in photos are used). PNG
  wallpapers are left out: they are nearly all flat graphics, and slow to decode just to find out.

Note that the set of discovered wallpapers is part of what a seed means: a machine with other
wallpapers renders other samples for the same seed. Pass ``system=False`` to restrict a library to the
built-in photos.

Textures are stored as uint8 RGB mip pyramids; look-ups are trilinear (bilinear within a level, linear
between the two nearest levels) with mirrored tiling, so a photo can cover a surface of any size
without visible seams.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

# Longest side a texture is kept at. Large enough that a tele view 2x closer than the wide view
# still finds real detail on typical surfaces, small enough that ~50 cached pyramids stay < 100 MB.
TEXTURE_MAX_SIDE = 768
# Photos used whole as a scene (the "layers" family) keep more pixels: the tele view of a layered
# photo can only show extra detail if the photo has it (2x a 640-px-wide view).
PHOTO_MAX_SIDE = 1280
WALLPAPER_DIRS = (Path("/usr/share/backgrounds"), Path("/usr/share/wallpapers"))
_MIN_WALLPAPER_SIDE = 400
_MAX_DRAWS = 30
_REMAP_ROW = 1024  # cv2.remap needs maps under 32767 columns; points are laid out in rows of this


# -- sources -----------------------------------------------------------------------------------
# Built-in photos and their roles, which scenes pick from:
#   asphalt  fine, isotropic grey grain (roads, concrete, metal once tinted)
#   brick    masonry (facades, walls)
#   foliage  leaves and grass (tree crowns, lawns)
#   object   photos of a subject (signs, framed pictures, floating objects, layered photos)
#   scenery  natural photos without one subject (facades once desaturated, fabrics, layered photos);
#            discovered wallpapers are scenery too
_SKIMAGE = {
    "gravel": "asphalt", "moon": "asphalt", "brick": "brick", "grass": "foliage",
    "astronaut": "object", "coffee": "object", "chelsea": "object", "rocket": "object", "cat": "object",
    "camera": "object", "coins": "object",
    "immunohistochemistry": "scenery", "hubble_deep_field": "scenery", "retina": "scenery",
}
_SKLEARN = {"china.jpg": "scenery", "flower.jpg": "foliage"}


@dataclass(frozen=True)
class TextureSource:
    """One photograph the library can load. ``key`` is unique and stable (``skimage:brick``,
    ``sklearn:china.jpg`` or the file's path)."""

    key: str
    role: str  # "asphalt" | "brick" | "foliage" | "object" | "scenery"


def _skimage_loader(name: str) -> Callable[[], np.ndarray]:
    def load() -> np.ndarray:
        import skimage.data

        return getattr(skimage.data, name)()

    return load


def _sklearn_loader(name: str) -> Callable[[], np.ndarray]:
    def load() -> np.ndarray:
        from sklearn.datasets import load_sample_image

        return load_sample_image(name)

    return load


def _file_loader(path: Path, max_side: int) -> Callable[[], np.ndarray]:
    def load() -> np.ndarray:
        from PIL import Image

        # Decoding a 5K wallpaper takes ~0.3 s; libjpeg's reduced decode reads it at 1/2, 1/4 or 1/8
        # size for a fraction of that, so pick the largest reduction that still covers max_side.
        with Image.open(path) as im:
            long_side = max(im.size)
        flags = cv2.IMREAD_COLOR
        for factor, flag in ((8, cv2.IMREAD_REDUCED_COLOR_8), (4, cv2.IMREAD_REDUCED_COLOR_4),
                             (2, cv2.IMREAD_REDUCED_COLOR_2)):
            if long_side / factor >= max_side:
                flags = flag
                break
        bgr = cv2.imread(str(path), flags)
        if bgr is None:
            raise OSError(f"cannot decode {path}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    return load


@functools.lru_cache(maxsize=1)
def _builtin_sources() -> tuple[TextureSource, ...]:
    keys = [(f"skimage:{n}", r) for n, r in _SKIMAGE.items()] + [(f"sklearn:{n}", r) for n, r in _SKLEARN.items()]
    return tuple(TextureSource(k, r) for k, r in keys)


def discover_wallpapers(dirs: tuple[Path, ...] = WALLPAPER_DIRS) -> tuple[TextureSource, ...]:
    """JPEG files under ``dirs`` (recursively, sorted), at least 400 px on each side."""
    from PIL import Image

    found = []
    for root in dirs:
        if not root.is_dir():
            continue
        for p in sorted(root.rglob("*")):
            if p.suffix.lower() not in (".jpg", ".jpeg") or not p.is_file():
                continue
            try:
                with Image.open(p) as im:
                    if min(im.size) < _MIN_WALLPAPER_SIDE or im.mode not in ("RGB", "RGBA", "P", "L"):
                        continue
            except Exception:
                continue
            found.append(TextureSource(str(p), "scenery"))
    return tuple(found)


def _loader(key: str, max_side: int) -> Callable[[], np.ndarray]:
    if key.startswith("skimage:"):
        return _skimage_loader(key.split(":", 1)[1])
    if key.startswith("sklearn:"):
        return _sklearn_loader(key.split(":", 1)[1])
    return _file_loader(Path(key), max_side)


def _to_rgb_uint8(img: np.ndarray, max_side: int) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = img[..., :3]
    if img.dtype != np.uint8:
        img = np.clip(img * (255.0 if img.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    h, w = img.shape[:2]
    s = max_side / max(h, w)
    if s < 1.0:
        img = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img)


def _read_only(img: np.ndarray) -> np.ndarray:
    img.setflags(write=False)  # shared through the caches below
    return img


@functools.lru_cache(maxsize=64)
def load_photo(key: str) -> np.ndarray:
    """(h, w, 3) uint8 RGB of a source at :data:`TEXTURE_MAX_SIDE`, cached per process (read-only)."""
    return _read_only(_to_rgb_uint8(_loader(key, TEXTURE_MAX_SIDE)(), TEXTURE_MAX_SIDE))


@functools.lru_cache(maxsize=32)
def load_scene_photo(key: str) -> np.ndarray:
    """(h, w, 3) uint8 RGB of a source at :data:`PHOTO_MAX_SIDE` (for photos used as a whole scene),
    cached per process (read-only); ~3 MB each, so a smaller cache than :func:`load_photo`'s."""
    return _read_only(_to_rgb_uint8(_loader(key, PHOTO_MAX_SIDE)(), PHOTO_MAX_SIDE))


@functools.lru_cache(maxsize=64)
def load_pyramid(key: str) -> MipPyramid:
    """The mip pyramid of a source at :data:`TEXTURE_MAX_SIDE`, cached per process."""
    return MipPyramid.from_image(load_photo(key))


class TextureLibrary:
    """An ordered list of texture sources with role-based picking.

    ``TextureLibrary.default()`` is the built-in photos plus any discovered wallpapers.
    """

    def __init__(self, sources: tuple[TextureSource, ...]) -> None:
        if not sources:
            raise ValueError("a texture library needs at least one source")
        self.sources = tuple(sources)

    @classmethod
    @functools.lru_cache(maxsize=2)
    def default(cls, system: bool = True) -> TextureLibrary:
        return cls(_builtin_sources() + (discover_wallpapers() if system else ()))

    def keys(self, *roles: str) -> list[str]:
        keys = [s.key for s in self.sources if not roles or s.role in roles]
        return keys or [s.key for s in self.sources]

    def pick(self, rng: np.random.Generator, *roles: str, exclude: str | None = None) -> str:
        """A random source key with one of ``roles`` (any source if none has them).

        Wallpapers include flat graphics (gradients, stripes) and some built-ins may be missing;
        draws that hit one are repeated, so only loadable photos with texture are returned (the check
        runs once per source, when first drawn).
        """
        keys = [k for k in self.keys(*roles) if k != exclude] or self.keys(*roles)
        for _ in range(_MAX_DRAWS):
            key = keys[int(rng.integers(len(keys)))]
            if is_textured(key):
                return key
        for key in keys + self.keys():
            if is_textured(key):
                return key
        raise RuntimeError("no texture source of this library can be loaded")


@functools.lru_cache(maxsize=None)
def is_textured(key: str) -> bool:
    """True for a photo that loads and has detail: on a 256-px-wide copy, fewer than 40 % of the
    pixels are flat (Sobel grey gradient under 0.02) and the mean gradient is at least 0.1. Rejects
    the gradients, stripes, starfields and blank images found among desktop wallpapers, and built-in
    images that this scikit-image would have to download."""
    try:
        img = load_photo(key)
    except Exception:
        return False
    if key.startswith(("skimage:", "sklearn:")):
        return True  # chosen by hand, some deliberately smooth (moon, rocket)
    g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
    g = cv2.resize(g, (256, max(8, round(256 * g.shape[0] / g.shape[1]))), interpolation=cv2.INTER_AREA)
    grad = np.abs(cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)) + np.abs(cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3))
    return bool((grad < 0.02).mean() < 0.4 and grad.mean() >= 0.1)


# -- pyramids and look-ups ------------------------------------------------------------------------
class MipPyramid:
    """A uint8 RGB image and its successive 2x reductions (``cv2.pyrDown``), down to ~8 px."""

    def __init__(self, levels: list[np.ndarray]) -> None:
        self.levels = levels
        h0, w0 = levels[0].shape[:2]
        self.hw = (h0, w0)
        # Exact per-level scale, since pyrDown rounds odd sizes up.
        self._scale = [(lv.shape[1] / w0, lv.shape[0] / h0) for lv in levels]

    @classmethod
    def from_image(cls, img: np.ndarray, min_side: int = 8) -> MipPyramid:
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"a texture is (h, w, 3) uint8, got {img.dtype} {img.shape}")
        levels = [np.ascontiguousarray(img)]
        while min(levels[-1].shape[:2]) >= 2 * min_side:
            levels.append(cv2.pyrDown(levels[-1]))
        return cls(levels)

    def sample(self, x: np.ndarray, y: np.ndarray, footprint: np.ndarray) -> np.ndarray:
        """Trilinear look-up at level-0 texel coordinates.

        Args:
            x, y: (N,) float texel coordinates at level 0 (pixel centres are integers); any range,
                the texture tiles by mirroring.
            footprint: (N,) texels of level 0 covered by one output pixel (selects the mip level).
        Returns:
            (N, 3) float32 RGB in [0, 1].
        """
        n = x.shape[0]
        out = np.empty((n, 3), np.float32)
        if n == 0:
            return out
        h0, w0 = self.hw
        # Wrap into one mirror period in float64 first: cv2.remap converts coordinates to 16-bit
        # fixed point and would overflow on a road texture tiled a kilometre away.
        x = np.mod(np.asarray(x, np.float64), 2 * w0)
        y = np.mod(np.asarray(y, np.float64), 2 * h0)
        top = len(self.levels) - 1
        lev = np.clip(np.log2(np.maximum(footprint, 1e-6)), 0, top)
        lo = np.minimum(lev.astype(np.int32), max(top - 1, 0))
        frac = (lev - lo).astype(np.float32)[:, None]
        for level in np.flatnonzero(np.bincount(lo, minlength=top + 1)):
            sel = lo == level
            a = self._bilinear(int(level), x[sel], y[sel])
            if level + 1 <= top:
                b = self._bilinear(int(level) + 1, x[sel], y[sel])
                a += (b - a) * frac[sel]
            out[sel] = a
        return out

    def _bilinear(self, level: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        sx, sy = self._scale[level]
        return remap_points(self.levels[level], (x + 0.5) * sx - 0.5, (y + 0.5) * sy - 0.5)


def remap_points(img: np.ndarray, x: np.ndarray, y: np.ndarray,
                 border: int = cv2.BORDER_REFLECT) -> np.ndarray:
    """Bilinear samples of ``img`` (h, w, C) at N points: (N, C) float32, uint8 images scaled to
    [0, 1]. Coordinates outside the image follow ``border`` (mirror tiling by default)."""
    n = x.shape[0]
    rows = max(1, math.ceil(n / _REMAP_ROW))
    mx = np.zeros(rows * _REMAP_ROW, np.float32)
    my = np.zeros(rows * _REMAP_ROW, np.float32)
    mx[:n] = x
    my[:n] = y
    res = cv2.remap(img, mx.reshape(rows, _REMAP_ROW), my.reshape(rows, _REMAP_ROW), cv2.INTER_LINEAR,
                    borderMode=border)
    res = res.reshape(rows * _REMAP_ROW, -1)[:n].astype(np.float32)
    if img.dtype == np.uint8:
        res *= np.float32(1.0 / 255.0)
    return res
