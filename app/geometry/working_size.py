"""The working size: the grid that stereo, the completion and the networks run on when a pair is larger
than a pixel budget, and the rig described on that grid.

A phone sends 12 MP; the service matches, completes and fuses at a budget of about half a megapixel
(docs/working-resolution.md has the measurements) and brings the disparity back to the input size. A pair
at or below the budget runs at its own size, unchanged.

Sizes are (h, w) in pixels; scales are working pixels per input pixel.
"""

from __future__ import annotations

import math

from app.geometry.rig import RigError, TeleWideRig

# The service's working budget (TW_WORK_PIXELS) and the command line's: the smallest round budget that keeps
# a KITTI frame (1242 x 376) at its own size; docs/working-resolution.md has what 1 and 2 MP measured.
DEFAULT_WORK_PIXELS = 500_000
# A working grid smaller than this (256 x 256) leaves SGBM's 7-px windows and the networks' strides with
# too few pixels to say anything; a request may not ask for less.
MIN_WORK_PIXELS = 256 * 256
# On the working grid the tele image has at most as many pixels per scene angle as the wide one. SGBM runs
# at tele resolution and its cost grows with the square of that ratio (pixels times disparities): a 2x
# tele at a 0.5-MP budget cost six times a KITTI frame's matching.
MAX_TELE_PX_PER_WORK_PX = 1.0


def work_hw_for_budget(wide_hw: tuple[int, int], pixels: int) -> tuple[int, int]:
    """The (h, w) of the working grid of a wide image of ``wide_hw`` for a budget of ``pixels``: the
    image's own size when it has at most that many pixels, else the largest grid with the image's aspect
    and at most ``pixels`` pixels (both sides rounded down).

    Args:
        wide_hw: (H, W) of the input wide image, pixels.
        pixels: the budget, >= MIN_WORK_PIXELS.
    """
    H, W = int(wide_hw[0]), int(wide_hw[1])
    if pixels < MIN_WORK_PIXELS:
        raise ValueError(f"a working budget needs at least {MIN_WORK_PIXELS} pixels, got {pixels}")
    if H * W <= pixels:
        return H, W
    s = math.sqrt(pixels / (H * W))
    h, w = max(8, math.floor(H * s)), max(8, math.floor(W * s))
    while h * w > pixels:  # floating-point rounding at the boundary
        w -= 1
    return h, w


def is_reduced(wide_hw: tuple[int, int], work_hw: tuple[int, int]) -> bool:
    """Whether the working grid is smaller than the input (False: the pair runs at its own size)."""
    return tuple(int(v) for v in work_hw) != tuple(int(v) for v in wide_hw)


def work_scale_x(wide_hw: tuple[int, int], work_hw: tuple[int, int]) -> float:
    """Working pixels per input pixel along x: a disparity in input px times this is in working px."""
    return int(work_hw[1]) / int(wide_hw[1])


def rig_on_work_grid(rig: TeleWideRig, work_hw: tuple[int, int]) -> TeleWideRig:
    """The rig of a pair resized to ``work_hw``: the tele rectangle scaled to the working grid and the tele
    image at the rig's own tele pixels per wide pixel, capped at :data:`MAX_TELE_PX_PER_WORK_PX`, with the
    rectangle's aspect (so the rig's 1 % aspect check holds exactly).

    The result carries no estimate: a rig=auto estimate describes the input grid (its report stays there).
    """
    if not is_reduced(rig.wide_hw, work_hw):
        return rig
    x0, y0, x1, y1 = rect = rig.rect_for_size(work_hw)
    k = min(rig.tele_px_per_wide_px, MAX_TELE_PX_PER_WORK_PX)
    tele_hw = (max(4, round((y1 - y0) * k)), max(4, round((x1 - x0) * k)))
    try:
        return TeleWideRig(tuple(int(v) for v in work_hw), rect, tele_hw)
    except RigError as exc:
        raise RigError(f"the rig does not fit the {work_hw[1]}x{work_hw[0]} working grid: {exc}") from None


def format_hw(hw: tuple[int, int]) -> str:
    """``WxH``, as the X-Work-Size header and the logs write a size."""
    return f"{int(hw[1])}x{int(hw[0])}"
