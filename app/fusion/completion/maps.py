"""What every completion method shares: the checked centre map and confidence, and how a method's fill is
merged with them and with its fallback."""

from __future__ import annotations

import numpy as np

from app.errors import InvalidInput
from app.geometry import TeleWideRig


def _check_centre(centre: np.ndarray, confidence: np.ndarray | None,
                  rig: TeleWideRig) -> tuple[np.ndarray, np.ndarray]:
    """The centre map as float32 and its confidence (1 where finite if not given), both (H, W)."""
    d = np.asarray(centre, np.float32)
    if d.shape != tuple(rig.wide_hw):
        raise InvalidInput(f"centre map is {d.shape}, the rig's wide image is {tuple(rig.wide_hw)}")
    if confidence is None:
        c = np.isfinite(d).astype(np.float32)
    else:
        c = np.asarray(confidence, np.float32)
        if c.shape != d.shape:
            raise InvalidInput(f"confidence is {c.shape}, the centre map is {d.shape}")
    return d, np.where(np.isfinite(d), np.clip(c, 0, 1), 0).astype(np.float32)


def _check_wide(wide: np.ndarray, rig: TeleWideRig) -> None:
    if wide.dtype != np.uint8 or wide.shape != tuple(rig.wide_hw) + (3,):
        raise InvalidInput(f"wide image must be uint8 {tuple(rig.wide_hw)}x3, got {wide.dtype} {wide.shape}")


def _keep_centre(d: np.ndarray, c: np.ndarray, filled: np.ndarray,
                 filled_conf: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Valid centre pixels keep their value and confidence, the others take ``filled``; the confidence is 0
    wherever the result is still NaN."""
    valid = np.isfinite(d)
    out = np.where(valid, d, filled).astype(np.float32)
    conf = np.where(valid, c, np.where(np.isfinite(out), filled_conf, 0))
    return out, conf.astype(np.float32)


def _apply_fallback(val: np.ndarray, conf: np.ndarray, fallback: np.ndarray | None,
                    fallback_confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Where ``val`` is NaN, take ``fallback`` (if given) with ``fallback_confidence``."""
    if fallback is None:
        return val, conf
    use = ~np.isfinite(val) & np.isfinite(fallback)
    return np.where(use, fallback, val), np.where(use, fallback_confidence, conf)
