"""Shared measurements for the render tests: sharpness as gradient energy, and synthetic textures."""

from __future__ import annotations

import cv2
import numpy as np
import pytest


def gradient_energy(image: np.ndarray, rows: slice, cols: slice) -> float:
    """Mean squared Sobel gradient of the grey image inside ``image[rows, cols]`` (uint8 RGB in)."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1)
    return float((gx[rows, cols] ** 2 + gy[rows, cols] ** 2).mean())


def texture(h: int, w: int, lo: int = 40, hi: int = 215, seed: int = 0) -> np.ndarray:
    """A uint8 (h, w, 3) grey texture of random 2 x 2 blocks in [lo, hi]: every blur shows in it."""
    rng = np.random.default_rng(seed)
    blocks = rng.integers(lo, hi + 1, size=((h + 1) // 2, (w + 1) // 2), dtype=np.uint8)
    grey = np.kron(blocks, np.ones((2, 2), np.uint8))[:h, :w]
    return np.repeat(grey[..., None], 3, axis=2)


@pytest.fixture
def sharpness():
    return gradient_energy


@pytest.fixture
def make_texture():
    return texture
