"""Where the tele field of view lies inside the wide image.

Coordinates are wide-image pixels. A tele rectangle is integer and half-open, ``x0 <= x < x1`` and
``y0 <= y < y1``, so it can index arrays directly. The tele image may have any pixel count as long as
its aspect matches the rectangle's within 1 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from app.geometry.errors import RigError

if TYPE_CHECKING:
    from app.geometry.rig_estimate import RigEstimate

ASPECT_TOLERANCE = 0.01


@dataclass(frozen=True)
class TeleWideRig:
    """A rectified wide/tele pair, described in wide pixels.

    Attributes:
        wide_hw: (H, W) of the wide image in pixels.
        tele_rect: (x0, y0, x1, y1) of the tele FOV in wide pixels, half-open, inside the wide frame.
        tele_hw: (h, w) of the tele image in tele pixels.
        estimate: the :class:`~app.geometry.rig_estimate.RigEstimate` this rig was rectified from
            (``rig=auto``), else None; not part of the rig's identity (equality ignores it).
    """

    wide_hw: tuple[int, int]
    tele_rect: tuple[int, int, int, int]
    tele_hw: tuple[int, int]
    estimate: RigEstimate | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        H, W = self.wide_hw
        x0, y0, x1, y1 = self.tele_rect
        if H < 8 or W < 8:
            raise RigError(f"wide image of {W}x{H} pixels is too small; it needs at least 8x8")
        if not (0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H):
            raise RigError(
                f"tele rectangle {self.tele_rect} must lie inside the {W}x{H} wide image "
                "with x0 < x1 and y0 < y1"
            )
        if x1 - x0 < 4 or y1 - y0 < 4:
            raise RigError(f"tele rectangle {self.tele_rect} is smaller than 4x4 wide pixels")
        th, tw = self.tele_hw
        if th < 4 or tw < 4:
            raise RigError(f"tele image of {tw}x{th} pixels is too small")
        rect_aspect = (x1 - x0) / (y1 - y0)
        tele_aspect = tw / th
        if abs(tele_aspect / rect_aspect - 1.0) > ASPECT_TOLERANCE:
            raise RigError(
                f"tele image aspect {tw}x{th} ({tele_aspect:.4f}) does not match the tele rectangle "
                f"{x1 - x0}x{y1 - y0} ({rect_aspect:.4f}) within 1 %; check the zoom or tele_rect"
            )

    @classmethod
    def centred(cls, wide_hw: tuple[int, int], zoom: float = 2.0,
                tele_hw: tuple[int, int] | None = None) -> TeleWideRig:
        """The phone default: the tele FOV is the centred W/zoom x H/zoom rectangle.

        ``tele_hw`` defaults to ``wide_hw``: both sensors have the same pixel count.
        """
        if not (isinstance(zoom, (int, float)) and math.isfinite(zoom) and zoom > 1.0):
            raise RigError(f"zoom must be a finite number above 1, got {zoom!r}")
        H, W = wide_hw
        rw, rh = max(1, round(W / zoom)), max(1, round(H / zoom))
        x0, y0 = (W - rw) // 2, (H - rh) // 2
        return cls(tuple(wide_hw), (x0, y0, x0 + rw, y0 + rh), tuple(tele_hw or wide_hw))

    @classmethod
    def from_rect(cls, wide_hw: tuple[int, int], tele_rect: tuple[int, int, int, int],
                  tele_hw: tuple[int, int] | None = None) -> TeleWideRig:
        """An explicit (possibly off-centre) tele rectangle; ``tele_hw`` defaults to ``wide_hw``."""
        return cls(tuple(wide_hw), tuple(int(v) for v in tele_rect), tuple(tele_hw or wide_hw))

    @classmethod
    def for_images(cls, wide_hw: tuple[int, int], tele_hw: tuple[int, int], zoom: float = 2.0,
                   tele_rect: tuple[int, int, int, int] | None = None) -> TeleWideRig:
        """The rig for a concrete pair: an explicit rectangle wins over the zoom."""
        if tele_rect is not None:
            return cls.from_rect(wide_hw, tele_rect, tele_hw)
        return cls.centred(wide_hw, zoom, tele_hw)

    def with_estimate(self, estimate: RigEstimate) -> TeleWideRig:
        """This rig, carrying the estimate it was made from."""
        return replace(self, estimate=estimate)

    # -- derived quantities -------------------------------------------------------------------
    @property
    def rect_hw(self) -> tuple[int, int]:
        x0, y0, x1, y1 = self.tele_rect
        return (y1 - y0, x1 - x0)

    @property
    def zoom(self) -> float:
        """Ratio of the wide FOV to the tele FOV, along x."""
        return self.wide_hw[1] / self.rect_hw[1]

    @property
    def tele_px_per_wide_px(self) -> float:
        """How many tele pixels cover one wide pixel; a disparity in tele pixels divided by this is in
        wide pixels."""
        return self.tele_hw[1] / self.rect_hw[1]

    @property
    def slices(self) -> tuple[slice, slice]:
        """(rows, cols) slices of the tele rectangle in a wide-sized array."""
        x0, y0, x1, y1 = self.tele_rect
        return slice(y0, y1), slice(x0, x1)

    def rect_for_size(self, hw: tuple[int, int]) -> tuple[int, int, int, int]:
        """The tele rectangle of this rig on a wide image resized to ``hw`` = (h, w) (e.g. a network's
        working size), rounded to whole pixels and kept at least 4x4 inside the frame."""
        H, W = self.wide_hw
        nh, nw = int(hw[0]), int(hw[1])
        sx, sy = nw / W, nh / H
        x0, y0, x1, y1 = self.tele_rect
        x0, y0 = min(round(x0 * sx), nw - 4), min(round(y0 * sy), nh - 4)
        return x0, y0, max(round(x1 * sx), x0 + 4), max(round(y1 * sy), y0 + 4)

    # -- masks ----------------------------------------------------------------------------------
    def tele_mask(self) -> np.ndarray:
        """(H, W) bool, True inside the tele FOV (the 'centre' of the paper's tables)."""
        m = np.zeros(self.wide_hw, bool)
        m[self.slices] = True
        return m

    def surround_mask(self) -> np.ndarray:
        """(H, W) bool, True outside the tele FOV (the paper's 'surround')."""
        return ~self.tele_mask()

    def seam_mask(self, width_px: int = 8) -> np.ndarray:
        """(H, W) bool, the strip of ``width_px`` wide pixels on each side of the tele border."""
        if width_px < 1:
            raise RigError(f"seam width must be at least 1 pixel, got {width_px}")
        H, W = self.wide_hw
        x0, y0, x1, y1 = self.tele_rect
        outer = np.zeros((H, W), bool)
        outer[max(0, y0 - width_px):min(H, y1 + width_px), max(0, x0 - width_px):min(W, x1 + width_px)] = True
        inner = np.zeros((H, W), bool)
        if x1 - x0 > 2 * width_px and y1 - y0 > 2 * width_px:
            inner[y0 + width_px:y1 - width_px, x0 + width_px:x1 - width_px] = True
        return outer & ~inner
