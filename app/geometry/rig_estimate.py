"""The estimate of a rig (``rig=auto``): the tele-to-wide map found in one wide/tele pair and how far to
trust it. A shared type: :mod:`app.geometry.rig_estimation` makes it, :class:`~app.geometry.rig.TeleWideRig`
carries it and the service reports it, so it lives below all of them."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from app.geometry.homography import map_centre_scale_rotation, map_corners_px, map_rect_px


@dataclass(frozen=True)
class RigEstimate:
    """The estimated tele-to-wide map and how far to trust it.

    Attributes:
        tele_to_wide: the 3x3 map at infinity, row-major, tele px -> wide px (``tele_mapping``).
        wide_hw, tele_hw: the image sizes it was estimated on.
        model: 'similarity' or 'homography' (the similarity left a large structured residual; the config's
            keystone_min_f and keystone_min_px).
        x_source: where the horizontal offset came from: 'nominal' (the centred rig), 'client'
            (tele_x0 or tele_rect) or 'scene' (points at infinity proved the nominal one wrong).
        matches: descriptor matches that passed the ratio test; inliers: those the fit explains.
        residual_px: RMS vertical residual of the inliers (their sub-pixel rows), wide px.
        similarity_residual_px: the same for the similarity when a homography was chosen.
        sigma: predicted 1-sigma errors: 'edge_px' (top/bottom edge), 'scale' (relative), 'rotation_deg'.
        reliable: whether every limit of the config holds; reason: why not ('' when reliable).
        time_ms: estimation time.
    """

    tele_to_wide: tuple[float, ...]
    wide_hw: tuple[int, int]
    tele_hw: tuple[int, int]
    model: str
    x_source: str
    matches: int
    inliers: int
    residual_px: float
    similarity_residual_px: float
    sigma: dict[str, float] = field(default_factory=dict)
    reliable: bool = True
    reason: str = ""
    time_ms: float = 0.0

    @property
    def H(self) -> np.ndarray:
        return np.asarray(self.tele_to_wide, np.float64).reshape(3, 3)

    @property
    def centre_px(self) -> tuple[float, float]:
        return map_centre_scale_rotation(self.H, self.tele_hw)[0]

    @property
    def scale(self) -> float:
        """Wide pixels per tele pixel at the tele centre."""
        return map_centre_scale_rotation(self.H, self.tele_hw)[1]

    @property
    def rotation_deg(self) -> float:
        return map_centre_scale_rotation(self.H, self.tele_hw)[2]

    @property
    def zoom(self) -> float:
        """Wide FOV over tele FOV along x, as :attr:`TeleWideRig.zoom`."""
        return self.wide_hw[1] / (self.scale * self.tele_hw[1])

    @property
    def rect_px(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) in wide px, unrounded, half-open convention: the tele FOV with its roll undone."""
        return map_rect_px(self.H, self.tele_hw)

    def corners_px(self) -> np.ndarray:
        """(4, 2) wide-pixel corners of the tele FOV as estimated (rolled), clockwise from top-left."""
        return map_corners_px(self.H, self.tele_hw)

    def to_dict(self) -> dict:
        """The JSON view the API and the CLI print (X-Tele-Rig, format=json)."""
        d = asdict(self)
        d.pop("tele_to_wide")
        d.update(tele_to_wide=[round(v, 9) for v in self.tele_to_wide], centre_px=[round(v, 3) for v in self.centre_px],
                 scale=round(self.scale, 6), zoom=round(self.zoom, 5), rotation_deg=round(self.rotation_deg, 4),
                 rect_px=[round(v, 2) for v in self.rect_px],
                 corners_px=[[round(float(x), 2), round(float(y), 2)] for x, y in self.corners_px()],
                 residual_px=round(self.residual_px, 4), similarity_residual_px=round(self.similarity_residual_px, 4),
                 sigma={k: round(v, 6) for k, v in self.sigma.items()}, time_ms=round(self.time_ms, 2))
        return d
