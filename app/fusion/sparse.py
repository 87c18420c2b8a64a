"""Sparse sampling of a disparity estimate for RGBD-SHG-SIDENet's disparity channel (paper Sec. V-B):
20 % of the valid pixels of the tele region and 12 % of the valid pixels of the surround (if it has any).

Sampling is by rank: every pixel gets a random score, and in each region the valid pixels with the lowest
scores are taken, exactly ``round(rate * n_valid)`` of them. This hits the rates exactly (not only in
expectation) on any region size. Inference uses a fixed score pattern drawn from a seed and the image size,
so the same input always gives the same samples; training draws fresh scores from a caller's Generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.errors import InvalidInput
from app.geometry import TeleWideRig


@dataclass(frozen=True)
class SparseConfig:
    """Sampling rates (fractions of valid pixels per region) and the inference pattern's seed."""

    rate_centre: float = 0.20
    rate_surround: float = 0.12
    seed: int = 20190610

    def __post_init__(self) -> None:
        if not (0 <= self.rate_centre <= 1 and 0 <= self.rate_surround <= 1):
            raise InvalidInput(f"sampling rates must lie in [0, 1], got {self}")


def fixed_scores(hw: tuple[int, int], seed: int) -> np.ndarray:
    """(H, W) float64 scores in [0, 1), a pure function of ``seed`` and the image size."""
    rng = np.random.default_rng([int(seed), int(hw[0]), int(hw[1])])
    return rng.random(tuple(hw))


def _take_lowest(scores: np.ndarray, candidates: np.ndarray, rate: float) -> np.ndarray:
    """Bool mask of the ``round(rate * n)`` candidate pixels with the lowest scores."""
    idx = np.flatnonzero(candidates)
    k = round(rate * idx.size)
    chosen = np.zeros(candidates.size, bool)
    if k:
        chosen[idx[np.argpartition(scores.ravel()[idx], k - 1)[:k]]] = True
    return chosen.reshape(candidates.shape)


def sample_with_scores(disparity: np.ndarray, rig: TeleWideRig, scores: np.ndarray,
                       config: SparseConfig = SparseConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Sample ``disparity`` by rank of ``scores`` at the configured per-region rates.

    Args:
        disparity: (H, W) float, wide pixels, NaN = invalid (never sampled).
        rig: splits the frame into the tele region and the surround; (H, W) = rig.wide_hw.
        scores: (H, W) float, any values; lower is sampled first.
    Returns:
        (sparse float32 (H, W), the sampled values and 0 elsewhere; mask bool (H, W), True where sampled).
    """
    d = np.asarray(disparity, np.float32)
    if d.shape != tuple(rig.wide_hw) or scores.shape != d.shape:
        raise InvalidInput(f"disparity {d.shape} and scores {scores.shape} must both be {tuple(rig.wide_hw)}")
    valid = np.isfinite(d)
    tele = rig.tele_mask()
    mask = (_take_lowest(scores, valid & tele, config.rate_centre)
            | _take_lowest(scores, valid & ~tele, config.rate_surround))
    return np.where(mask, d, 0).astype(np.float32), mask


def sample_sparse(disparity: np.ndarray, rig: TeleWideRig,
                  config: SparseConfig = SparseConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic sampling for inference (the fixed pattern of ``config.seed`` and the image size).

    See :func:`sample_with_scores` for shapes.
    """
    return sample_with_scores(disparity, rig, fixed_scores(rig.wide_hw, config.seed), config)


def sample_sparse_random(disparity: np.ndarray, rig: TeleWideRig, rng: np.random.Generator,
                         config: SparseConfig = SparseConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Random sampling for training: a fresh pattern from ``rng`` on every call.

    See :func:`sample_with_scores` for shapes.
    """
    return sample_with_scores(disparity, rig, rng.random(tuple(rig.wide_hw)), config)
