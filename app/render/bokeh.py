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

An image larger than the working grid its disparity was computed on (a phone's 12 MP) is rendered in two
scales (:func:`render_bokeh`'s ``work_hw``): the layers are composited on the working grid, which costs
what a working-size picture costs, and the result is resized to the full size; the full-size image's own
detail above that grid's resolution is then added back where the full-size map says a pixel is blurred by
less than one working pixel. The sharp subject keeps every input pixel; what is blurred by more than a
working pixel had no such detail left to keep.
"""

from __future__ import annotations

import math
from numbers import Real

import cv2
import numpy as np

from app.errors import InvalidInput
from app.geometry.resample import fill_invalid_nearest, resize_map
from app.render.focus import check_disparity, check_focus_xy, nearest_valid_xy, postprocess_for_focus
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
# The two-scale render finishes the full-size picture in strips of this many rows: a few MiB at a time
# instead of several more full-size float copies of the image (each 144 MiB at 12 MP).
_STRIP_ROWS = 128
_DECODE_LUT = srgb8_to_linear(np.arange(256, dtype=np.uint8)).reshape(1, 256)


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
                 highlight_boost: float = 0.0, postprocess: bool = True,
                 work_hw: tuple[int, int] | None = None) -> np.ndarray:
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
        work_hw: (h, w) of a working grid smaller than the image: composite there and add the image's
            full-size detail back (module docstring); None or the image's own size renders at full size.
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
    if work_hw is not None and tuple(int(v) for v in work_hw) != d.shape:
        return _render_two_scale(image, d, (fx, fy), strength, max_radius, highlight_boost, postprocess,
                                 (int(work_hw[0]), int(work_hw[1])))

    if postprocess:
        d = postprocess_for_focus(d, (fx, fy))
    d = fill_invalid_nearest(d)
    radius = coc_radius_px(d, float(d[fy, fx]), strength, max_radius)

    linear = expand_highlights(srgb8_to_linear(image), highlight_boost)
    blurred = composite_layers(linear, radius, layer_radii(max_radius))
    return linear_to_srgb8(compress_highlights(blurred, highlight_boost))


def _linear(image: np.ndarray, highlight_boost: float) -> np.ndarray:
    """Linear light of an sRGB image, highlights expanded (cv2.LUT: srgb8_to_linear's values, 5x faster)."""
    return expand_highlights(cv2.LUT(image, _DECODE_LUT), highlight_boost)


def _render_two_scale(image: np.ndarray, d: np.ndarray, focus: tuple[int, int], strength: float, max_radius: float,
                      highlight_boost: float, postprocess: bool, work_hw: tuple[int, int]) -> np.ndarray:
    """:func:`render_bokeh` composited on the ``work_hw`` grid, with the image's detail added back at its size.

    ``d``: the checked (H, W) map, NaN = invalid; ``focus``: a valid pixel of it.
    """
    H, W = d.shape
    h, w = work_hw
    if not (8 <= h <= H and 8 <= w <= W):
        raise InvalidInput(f"a render grid of {w}x{h} must lie between 8x8 and the image's {W}x{H}")
    s = W / w  # input px per working px, along x (the axis disparities measure)
    d_w = resize_map(d, work_hw) / np.float32(s)
    fx, fy = focus
    fw = nearest_valid_xy(np.isfinite(d_w), min(w - 1, int((fx + 0.5) * w / W)), min(h - 1, int((fy + 0.5) * h / H)))
    filled_w = fill_invalid_nearest(d_w)
    post_w = fill_invalid_nearest(postprocess_for_focus(d_w, fw)) if postprocess else filled_w
    # the focus keeps the disparity the full-size map has there, as the single-scale render does
    focus_d = float(d[fy, fx])
    radius_w = coc_radius_px(post_w, focus_d / s, strength, max_radius / s)
    linear = _linear(image, highlight_boost)
    linear_w = cv2.resize(linear, (w, h), interpolation=cv2.INTER_AREA)
    blurred_w = composite_layers(linear_w, radius_w, layer_radii(max_radius / s))
    # Algorithm 1's suppression, as a factor the full-size disparity takes from the working grid (when it
    # suppressed anything), and the working grid's radius for the pixels the full-size map has no value for
    suppressed = not np.array_equal(post_w, filled_w)
    with np.errstate(invalid="ignore", divide="ignore"):
        factor_w = np.where(filled_w > 0, post_w / filled_w, 1).astype(np.float32) if suppressed else None
    holes = bool(np.isnan(d).any())
    coarse_w = np.abs(radius_w) * np.float32(s) if holes else None
    out = np.empty_like(image)
    u = ((np.arange(W, dtype=np.float32) + 0.5) * np.float32(w / W) - 0.5)[None, :]
    for y0 in range(0, H, _STRIP_ROWS):
        y1 = min(H, y0 + _STRIP_ROWS)
        v = ((np.arange(y0, y1, dtype=np.float32) + 0.5) * np.float32(h / H) - 0.5)[:, None]
        map_x, map_y = np.repeat(u, y1 - y0, axis=0), np.repeat(v, W, axis=1)

        def up(grid: np.ndarray) -> np.ndarray:
            return cv2.remap(grid, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

        # Detail the working grid cannot hold, kept in proportion to how little the full-size map blurs a
        # pixel: all of it in focus, none from one working pixel of radius on.
        d_strip = d[y0:y1] if factor_w is None else d[y0:y1] * up(factor_w)
        radius = np.abs(coc_radius_px(np.nan_to_num(d_strip, nan=focus_d) if holes else d_strip, focus_d, strength,
                                      max_radius))
        if holes:
            radius = np.where(np.isnan(d_strip), up(coarse_w), radius)
        keep = np.clip(1.0 - radius / np.float32(s), 0.0, 1.0)
        detail = cv2.subtract(linear[y0:y1], up(linear_w))
        blurred = cv2.add(up(blurred_w), cv2.multiply(detail, cv2.merge([keep, keep, keep])))
        out[y0:y1] = linear_to_srgb8(compress_highlights(blurred, highlight_boost))
    return out
