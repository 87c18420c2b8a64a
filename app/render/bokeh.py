"""Synthetic shallow depth of field from an image and its disparity map.

Method: layered scatter. The signed circle-of-confusion radius (:func:`app.render.lens.coc_radius_px`)
is sliced into a bounded set of layers; each pixel is shared between the two layers whose radii
bracket its own (a hat weight, so depth ramps show no banding). Each layer's premultiplied colour and
alpha are blurred with that layer's disc - for a layer with a single radius, gathering with a disc is
exactly scattering each pixel's disc - and the layers are composited back to front with "over".

Occlusion follows from the order: a layer covers everything behind it where its own blurred alpha is
1, so a sharp foreground never spreads onto the background behind it, and a blurred foreground spreads
over the background as a translucent fringe. Where a background layer has a hole (the pixels hidden
by the foreground), the final colour is divided by the accumulated alpha, which fills the hole with the
colours that are present instead of black: no dark halo around blurred foregrounds.
"""

from __future__ import annotations

import math
from numbers import Real

import cv2
import numpy as np

from app.errors import InvalidInput
from app.render.focus import (check_disparity, check_focus_xy, fill_invalid_nearest, nearest_valid_xy,
                              postprocess_for_focus)
from app.render.lens import coc_radius_px, disc_kernel
from app.render.tone import compress_highlights, expand_highlights, linear_to_srgb8, srgb8_to_linear

# Blur radius (pixels) per pixel of disparity difference; 0.5 blurs a background 32 px of disparity
# behind the focus by the default maximum radius.
DEFAULT_STRENGTH = 0.5
DEFAULT_MAX_RADIUS = 16.0
# Render cost grows with the radius; beyond this a request is refused rather than left to run long.
MAX_RADIUS_LIMIT = 64.0
# A clipped white counts as 1 + boost; beyond this it would outweigh every pixel it is averaged with
# and float32 arithmetic would approach overflow for absurd requests.
HIGHLIGHT_BOOST_LIMIT = 100.0

# Layer radii step by 1 px up to this radius, then geometrically by _LAYER_RATIO: neighbouring radii
# differ by at most ~1.5x (a pixel between them is a mix of both discs), while the layer count grows
# only with log(max_radius).
_LINEAR_LAYERS_UP_TO = 4.0
_LAYER_RATIO = 1.3
# Layers with a radius of at least twice this are blurred at 1/2, 1/4, ... resolution, keeping the
# disc's radius at least this many low-resolution pixels: the detail lost is invisible under a blur
# that large, the disc edge stays crisp (a smaller disc, upsampled, reads as a soft blob), and the
# cost of a blur stops growing with the radius.
_MIN_DOWNSAMPLED_RADIUS = 5.0
# Accumulated alpha below this counts as empty (only reachable far outside every layer's support).
_ALPHA_EPS = 1e-6


def layer_radii(max_radius_px: float) -> np.ndarray:
    """The signed radii (pixels) of the render layers, ascending, i.e. back (far) to front (near).

    Args:
        max_radius_px: >= 0.
    Returns:
        float32 (K,), symmetric about 0, with 0 and +-max_radius_px included; K <= 2 * (5 + log(R / 4) /
        log(1.3)) + 1, e.g. 19 layers for R = 16 and 31 for R = 64.
    """
    mags = [0.0]
    r = 1.0
    while r < max_radius_px:
        mags.append(r)
        r = r + 1.0 if r < _LINEAR_LAYERS_UP_TO else r * _LAYER_RATIO
    if max_radius_px > 0:
        # A last layer less than half a step below the maximum is replaced by it, not given a twin.
        if len(mags) > 1 and max_radius_px - mags[-1] < 0.5 * (r - mags[-1]):
            mags.pop()
        mags.append(float(max_radius_px))
    mags_a = np.asarray(mags, np.float32)
    return np.concatenate([-mags_a[:0:-1], mags_a])


def _downsample_factor(radius_px: float) -> int:
    """The largest power of two s with radius / s >= _MIN_DOWNSAMPLED_RADIUS (1 for small radii)."""
    if radius_px < 2 * _MIN_DOWNSAMPLED_RADIUS:
        return 1
    return 2 ** int(math.floor(math.log2(radius_px / _MIN_DOWNSAMPLED_RADIUS)))


def blur_disc(rgba: np.ndarray, radius_px: float) -> np.ndarray:
    """Convolve a premultiplied (h, w, 4) float32 layer with a disc of ``radius_px`` pixels.

    Borders reflect, so an image edge does not read as transparent. Radii of at least
    2 * _MIN_DOWNSAMPLED_RADIUS are blurred at 1/s resolution (s a power of two): the layer is padded to
    a multiple of s so that area-averaging down and bilinear up are exact factors of s and the disc
    stays centred.
    """
    if radius_px < 0.5:
        return rgba
    s = _downsample_factor(radius_px)
    if s == 1:
        return cv2.filter2D(rgba, -1, disc_kernel(float(radius_px)), borderType=cv2.BORDER_REFLECT)
    h, w = rgba.shape[:2]
    padded = cv2.copyMakeBorder(rgba, 0, -h % s, 0, -w % s, cv2.BORDER_REFLECT)
    ph, pw = padded.shape[:2]
    small = cv2.resize(padded, (pw // s, ph // s), interpolation=cv2.INTER_AREA)
    small = cv2.filter2D(small, -1, disc_kernel(float(radius_px) / s), borderType=cv2.BORDER_REFLECT)
    return cv2.resize(small, (pw, ph), interpolation=cv2.INTER_LINEAR)[:h, :w]


def _layer_boxes(f: np.ndarray, n_layers: int, margins: list[int]) -> list[tuple[slice, slice] | None]:
    """For each layer k, the bounding box of the pixels with a share in it (|f - k| < 1), grown by
    ``margins[k]`` and clipped to the image; None for an empty layer.

    One pass over the image for all layers: a pixel touches layer floor(f) and, unless f is a whole
    number, floor(f) + 1.
    """
    h, w = f.shape
    lower = np.floor(f).astype(np.intp)
    upper = np.where(f > lower, lower + 1, lower)
    in_row = np.zeros((h, n_layers), bool)
    in_col = np.zeros((w, n_layers), bool)
    for layer_index in (lower, upper):
        in_row[np.arange(h)[:, None], layer_index] = True
        in_col[np.arange(w)[None, :], layer_index] = True
    boxes: list[tuple[slice, slice] | None] = []
    for k, m in enumerate(margins):
        rows, cols = np.flatnonzero(in_row[:, k]), np.flatnonzero(in_col[:, k])
        boxes.append(None if rows.size == 0 else
                     (slice(max(0, rows[0] - m), min(h, rows[-1] + 1 + m)),
                      slice(max(0, cols[0] - m), min(w, cols[-1] + 1 + m))))
    return boxes


def composite_layers(linear: np.ndarray, signed_radius_px: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Blur ``linear`` by the per-pixel radius with layered back-to-front compositing.

    Args:
        linear: (H, W, 3) float32 linear light.
        signed_radius_px: (H, W) float32 within [radii[0], radii[-1]]; larger = nearer.
        radii: (K,) ascending layer radii from :func:`layer_radii`.
    Returns:
        (H, W, 3) float32 linear light, each pixel a weighted mean of input colours.
    """
    h, w = signed_radius_px.shape
    # Fractional layer index of every pixel; layer k's share is the hat max(0, 1 - |f - k|).
    f = np.interp(signed_radius_px, radii, np.arange(len(radii), dtype=np.float32)).astype(np.float32)
    # A layer's blur reaches its radius beyond its pixels, plus a low-resolution pixel if downsampled.
    margins = [math.ceil(abs(float(r))) + _downsample_factor(abs(float(r))) + 1 for r in radii]
    acc = np.zeros((h, w, 4), np.float32)          # premultiplied colour + alpha, composited so far
    weight_behind = np.zeros((h, w), np.float32)   # each pixel's layer shares at or behind layer k
    for k, (r, box) in enumerate(zip(radii, _layer_boxes(f, len(radii), margins))):
        if box is None:
            continue
        share = np.maximum(1.0 - np.abs(f[box] - np.float32(k)), 0.0)
        behind = weight_behind[box]
        behind += share
        # "Over" needs coverage relative to what is left: a pixel split 50/50 between two layers is
        # fully covered by the back one and half-covered by the front one, and then nothing farther
        # leaks through it.
        layer = np.zeros(share.shape + (4,), np.float32)
        np.divide(share, behind, out=layer[..., 3], where=behind > 0)
        np.multiply(linear[box], layer[..., 3:4], out=layer[..., :3])
        layer = blur_disc(layer, abs(float(r)))
        region = acc[box]
        region *= 1.0 - layer[..., 3:4]
        region += layer
    return acc[..., :3] / np.maximum(acc[..., 3:4], _ALPHA_EPS)


def _check_number(name: str, value: object, upper: float | None = None) -> float:
    """``value`` as a float if it is a finite real in [0, upper]; InvalidInput otherwise."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value) \
            or value < 0 or (upper is not None and value > upper):
        limit = f"[0, {upper:g}]" if upper is not None else ">= 0"
        raise InvalidInput(f"{name} must be a finite number {limit}, got {value!r}")
    return float(value)


def _check_image(image: np.ndarray, disparity_hw: tuple[int, int]) -> None:
    if not (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3
            and image.shape[2] == 3):
        raise InvalidInput(f"image must be a uint8 (H, W, 3) RGB array, got "
                           f"{getattr(image, 'shape', None)} {getattr(image, 'dtype', type(image))}")
    if image.shape[:2] != disparity_hw:
        raise InvalidInput(f"image is {image.shape[1]}x{image.shape[0]} but the disparity map is "
                           f"{disparity_hw[1]}x{disparity_hw[0]}")


def render_bokeh(image: np.ndarray, disparity: np.ndarray, focus_xy: object,
                 strength: float = DEFAULT_STRENGTH, max_radius: float = DEFAULT_MAX_RADIUS,
                 highlight_boost: float = 0.0, postprocess: bool = True) -> np.ndarray:
    """Render a shallow depth of field focused at ``focus_xy``.

    Args:
        image: uint8 (H, W, 3) sRGB, an all-in-focus photo.
        disparity: (H, W) disparity in pixels for ``image`` (larger = nearer); NaN/inf = invalid,
            filled from the nearest valid pixel.
        focus_xy: (x, y) in image pixels, 0 <= x <= W - 1, 0 <= y <= H - 1; a focus on an invalid
            pixel uses the nearest valid one.
        strength: blur radius in pixels per pixel of disparity difference from the focus, >= 0
            (A / 2B for a lens of aperture A and a stereo baseline B; see app.render.lens).
        max_radius: the blur radius is clipped to this, pixels, in [0, MAX_RADIUS_LIMIT].
        highlight_boost: in [0, HIGHLIGHT_BOOST_LIMIT]; > 0 makes bright out-of-focus points bloom
            into brighter discs (see app.render.tone.expand_highlights). 0 is a plain lens blur.
        postprocess: apply the paper's Algorithm 1 (:func:`postprocess_for_focus`) first. It blurs
            regions at the focus depth that are not connected to the focused object - meant for
            wrongly estimated ones, but real objects at that depth standing apart are blurred too.
    Returns:
        uint8 (H, W, 3) sRGB.
    Raises:
        InvalidInput for a wrong image or map, an off-image focus, a map with no valid pixel, or a
        non-finite, negative or over-the-limit strength, max_radius or highlight_boost.
    """
    d = check_disparity(disparity)
    _check_image(image, d.shape)
    strength = _check_number("strength", strength)
    max_radius = _check_number("max_radius", max_radius, upper=MAX_RADIUS_LIMIT)
    highlight_boost = _check_number("highlight_boost", highlight_boost, upper=HIGHLIGHT_BOOST_LIMIT)
    fx, fy = nearest_valid_xy(~np.isnan(d), *check_focus_xy(focus_xy, d.shape))

    if postprocess:
        d = postprocess_for_focus(d, (fx, fy))
    d = fill_invalid_nearest(d)
    radius = coc_radius_px(d, float(d[fy, fx]), strength, max_radius)

    linear = expand_highlights(srgb8_to_linear(image), highlight_boost)
    blurred = composite_layers(linear, radius, layer_radii(max_radius))
    return linear_to_srgb8(compress_highlights(blurred, highlight_boost))
