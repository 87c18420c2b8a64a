"""Colour transfer for the renderer: sRGB <-> linear light, and the highlight boost.

Blur happens in linear light because a defocused lens averages radiance, not gamma-encoded code values;
averaging sRGB codes darkens bright-dark edges and dims bokeh discs.
"""

from __future__ import annotations

import numpy as np

# Decoding uint8 is a 256-entry table. Encoding quantises linear light to 16 bits first: the smallest
# step between two sRGB codes (at code 0 -> 1) is 3.0e-4 in linear light, about 20 of these steps, so
# every code survives a decode-encode round trip unchanged.
_ENCODE_STEPS = 65535

# Linear values above this (sRGB code ~225) count as highlights for the boost.
HIGHLIGHT_THRESHOLD = 0.75


def _srgb_to_linear(v: np.ndarray) -> np.ndarray:
    """The sRGB decoding curve (IEC 61966-2-1) on values in [0, 1]."""
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(v: np.ndarray) -> np.ndarray:
    """The sRGB encoding curve on linear values in [0, 1]."""
    return np.where(v <= 0.0031308, v * 12.92, 1.055 * np.power(v, 1 / 2.4) - 0.055)


_DECODE_LUT = _srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)
_ENCODE_LUT = np.clip(np.rint(_linear_to_srgb(np.arange(_ENCODE_STEPS + 1) / _ENCODE_STEPS) * 255),
                      0, 255).astype(np.uint8)


def srgb8_to_linear(image: np.ndarray) -> np.ndarray:
    """uint8 sRGB (any shape) to float32 linear light in [0, 1], same shape."""
    return _DECODE_LUT[image]


def linear_to_srgb8(linear: np.ndarray) -> np.ndarray:
    """float linear light (any shape; clipped to [0, 1]) to uint8 sRGB, same shape."""
    idx = np.clip(linear, 0.0, 1.0) * _ENCODE_STEPS
    np.rint(idx, out=idx)
    return _ENCODE_LUT[idx.astype(np.uint16)]  # 16-bit indices: the table's size, half the memory traffic


def _check_boost(boost: float) -> None:
    if not (np.isfinite(boost) and boost >= 0):
        raise ValueError(f"boost must be finite and >= 0, got {boost!r}")


def expand_highlights(linear: np.ndarray, boost: float,
                      threshold: float = HIGHLIGHT_THRESHOLD) -> np.ndarray:
    """Raise highlights before the blur, as if clipped pixels had held more light than the sensor kept.

    The brightest channel v of a pixel maps to ``e(v) = v + boost * u**2`` with
    ``u = (v - threshold) / (1 - threshold)`` above the threshold and ``e(v) = v`` below, so e is
    smooth (C1) and monotone, and a clipped white (v = 1) becomes ``1 + boost``. All three channels are
    scaled by ``e(v) / v``, which keeps the hue of coloured highlights.

    Args:
        linear: (..., 3) float32 linear light in [0, 1].
        boost: >= 0; 0 returns the input unchanged.
        threshold: linear value in [0, 1) where the boost starts.
    Returns:
        (..., 3) float32, values in [0, 1 + boost]. :func:`compress_highlights` is its exact inverse.
    """
    _check_boost(boost)
    if boost == 0:
        return linear
    v = linear.max(axis=-1, keepdims=True)
    u = np.clip((v - threshold) / (1.0 - threshold), 0.0, None)
    gain = (v + boost * u * u) / np.maximum(v, 1e-12)
    return (linear * gain).astype(np.float32, copy=False)


def compress_highlights(linear: np.ndarray, boost: float,
                        threshold: float = HIGHLIGHT_THRESHOLD) -> np.ndarray:
    """The inverse of :func:`expand_highlights`, applied after the blur.

    Pixels that were not blurred come back exactly; a blurred bright point keeps the extra energy it
    was given, so its bokeh disc stays brighter than a plain average would leave it.

    Args:
        linear: (..., 3) float32 linear light in [0, 1 + boost].
        boost, threshold: as given to :func:`expand_highlights`.
    Returns:
        (..., 3) float32 in [0, 1].
    """
    _check_boost(boost)
    if boost == 0:
        return linear
    x = linear.max(axis=-1, keepdims=True)
    t, s = threshold, 1.0 - threshold
    # Solve boost * u**2 + s * u - (x - t) = 0 for u >= 0, i.e. v = t + s * u with e(v) = x.
    excess = np.clip(x - t, 0.0, None)
    u = (2.0 * excess) / (s + np.sqrt(s * s + 4.0 * boost * excess))   # cancellation-free root
    v = np.where(x > t, t + s * u, x)
    gain = v / np.maximum(x, 1e-12)
    return np.clip(linear * gain, 0.0, 1.0).astype(np.float32, copy=False)
