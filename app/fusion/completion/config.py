"""The completion's settings: one frozen dataclass per part, and how a recorded completion reads back."""

from __future__ import annotations

from dataclasses import dataclass, field

from app.dataclass_io import config_from_dict
from app.errors import InvalidInput
from app.fusion.completion.segments import SegmentConfig


METHODS = ("row", "planes", "geodesic", "fgs")
CENTRE_HOLES = ("row", "background", "background_column", "learned", "method")


@dataclass(frozen=True)
class StreetConfig:
    """Street sides: what lies left and right of the tele FOV in a street scene.

    A camera looking down a street sees the road and, beside it, facades, parked cars and fences that run
    along the road, parallel to the optical axis. Such a surface has disparity zero at the vanishing point
    (the tele FOV's centre: the two cameras' parallel axes) and its disparity grows linearly with the
    distance from it, so a row whose FOV edge at column ``x_e`` shows disparity ``e`` continues outward as
    ``e * (x - cx) / (x_e - cx)``. The road itself keeps its disparity along a row. A row continues as road
    when its edge value is not in front of the ground plane there (within ``road_tol_px``); otherwise
    (an object, or a row above the horizon) it continues as a side surface. A band plane fitted to the
    centre does neither: on the real train split's KITTI frames the planes were wrong on about 80 % of the
    pixels beside the FOV.

    The scene counts as a street when the centre shows a ground plane (:func:`ground_plane`) whose horizon
    (its zero-disparity row at ``cx``) lies between ``horizon[0]`` and ``horizon[1]`` of the image height.
    A room or a close-up has no such horizon (Middlebury: far above the image, or no ground at all), and
    nothing changes for it.

    Attributes:
        enabled: whether street sides are used at all.
        edge_matches: the row's matches nearest the FOV's edge whose median gives ``e`` (and ``x_e``); the
            right edge includes SGBM's band right of the FOV.
        road_tol_px: how far in front of the ground plane an edge value may lie and still be road.
        horizon: the range of the horizon row, as fractions of the image height, for a street.
        down_to_ground: below the FOV, continue what stands in its last rows (a car, a wall) straight down
            until the ground plane comes nearer than it (an upright surface's disparity does not change
            with the row); else the rows below take the ground plane alone.
        hidden_strip: continue the left side into the FOV too, over each row's pixels left of its first
            match (:func:`street_strip`). The tele image does not see them: a wide pixel at x with
            disparity d is seen at x - d, left of the tele's edge. They are the same street side as the
            columns left of the FOV, so the same continuation holds; the row's neighbour holds it
            constant instead.
        smooth_rows: each row's continuation (its value at the FOV's edge and its slope) is the running
            median over this fraction of the FOV's rows centred on it; 0 takes each row alone.
        min_scale_px: a scene whose measured scale (the FOV's median disparity, px of the map the completion
            runs on) is below this is no street to the sides (0: any scale).
    """

    enabled: bool = True
    edge_matches: int = 8
    road_tol_px: float = 3.0
    horizon: tuple[float, float] = (0.3, 0.7)
    down_to_ground: bool = True
    hidden_strip: bool = True
    smooth_rows: float = 0.2
    min_scale_px: float = 0.0

    def __post_init__(self) -> None:
        if not (self.edge_matches >= 1 and self.road_tol_px >= 0 and len(self.horizon) == 2
                and 0 <= self.smooth_rows <= 1 and self.min_scale_px >= 0
                and 0 <= self.horizon[0] <= self.horizon[1] <= 1):
            raise InvalidInput(f"invalid street config {self}")


@dataclass(frozen=True)
class PlaneConfig:
    """Background planes.

    Attributes:
        n_bands: horizontal bands the tele FOV's rows are split into; one plane per band.
        quantile: the fraction of each band's centre pixels with the smallest disparity taken as background
            (1.0: all of them, the band's dominant plane wins the RANSAC).
        vertical: 'plane' extends the top/bottom band's plane above/below the tele FOV with its fitted
            vertical slope; 'constant' holds the value of the FOV's top/bottom row.
        inlier_px: RANSAC inlier threshold and IRLS (Huber) scale, wide pixels.
        ransac_iters: RANSAC hypotheses per band (from a fixed seed: the fit is deterministic).
        behind_penalty: RANSAC score penalty per point behind a hypothesis (see :func:`fit_plane_robust`).
        min_points: bands with fewer background points borrow the nearest good band's plane.
        max_points: background points per band are subsampled to this many for speed.
        ground_rows: the fraction of the tele FOV's rows, counted from its bottom, that a separate ground
            plane is fitted to (all their valid pixels, not a background quantile); the rows below the FOV
            then take that plane instead of the bottom band's. A street's road and a room's floor fill the
            bottom of the picture, and their disparity grows linearly toward the bottom edge; a band's
            plane fitted to the background above them does not. 0 turns it off.
        ground_slope_x: whether the ground plane keeps its fitted horizontal slope; False fits d = b y + c
            (a level ground seen by a level rectified rig has no horizontal slope).
        street: the sides of the tele FOV's rows in a street scene (:class:`StreetConfig`).
    """

    n_bands: int = 8
    quantile: float = 1.0
    vertical: str = "constant"
    inlier_px: float = 2.5
    ransac_iters: int = 64
    behind_penalty: float = 1.0
    min_points: int = 30
    max_points: int = 1000
    ground_rows: float = 0.25
    ground_slope_x: bool = True
    street: StreetConfig = field(default_factory=StreetConfig)

    def __post_init__(self) -> None:
        if not (self.n_bands >= 1 and 0 < self.quantile <= 1 and self.inlier_px > 0 and self.min_points >= 3
                and 0 <= self.ground_rows <= 1):
            raise InvalidInput(f"invalid plane config {self}")
        if self.vertical not in ("plane", "constant"):
            raise InvalidInput(f"vertical must be 'plane' or 'constant', got {self.vertical!r}")


@dataclass(frozen=True)
class GeodesicConfig:
    """Geodesic nearest-value fill.

    Attributes:
        sigma_color: colour difference (RGB, 0-255) that doubles the cost of a step; smaller stops the
            fill at weaker edges.
        cutoff_px: geodesic distance (in wide pixels of flat colour) beyond which the planes are used.
        scale: working scale of the graph search (0.5 = half resolution), for speed.
        blur_px: Gaussian sigma (wide px) applied to the guide so texture noise does not read as edges.
    """

    sigma_color: float = 5.0
    cutoff_px: float = 12.0
    scale: float = 0.5
    blur_px: float = 1.0

    def __post_init__(self) -> None:
        if not (self.sigma_color > 0 and self.cutoff_px >= 0 and 0 < self.scale <= 1 and self.blur_px >= 0):
            raise InvalidInput(f"invalid geodesic config {self}")


@dataclass(frozen=True)
class FgsFillConfig:
    """Confidence-weighted FGS propagation.

    Attributes:
        lam, sigma_color: FGS smoothness weight and guide colour range (0-255).
        min_support: pixels whose filtered confidence is below this take the fallback (the planes).
    """

    lam: float = 100.0
    sigma_color: float = 2.0
    min_support: float = 0.02

    def __post_init__(self) -> None:
        if not (self.lam > 0 and self.sigma_color > 0 and self.min_support >= 0):
            raise InvalidInput(f"invalid FGS fill config {self}")


@dataclass(frozen=True)
class CompletionConfig:
    """How :func:`complete_surround` fills the pixels without a centre estimate.

    Attributes:
        method: 'row' (:func:`row_fill`), 'planes' (:func:`background_planes` alone), 'geodesic' (geodesic
            fill with the planes beyond the cut-off: the ``prop`` fusion mode) or 'fgs' (:func:`fgs_fill`
            with the planes where FGS has no support).
        decay_px: the confidence of a filled pixel is its source's times exp(-distance / decay_px).
        plane_confidence: the confidence given to pixels filled from the background planes.
        centre_holes: 'row' closes the holes inside the tele FOV with the nearest valid value in their row
            (:func:`fill_centre_holes`) before the method fills the rest; 'background' with the farther of
            the row's two neighbours, where it has both; 'background_column' as 'background', and in a
            street a hole with a match left of it in its row takes the nearer of the row's background and
            its column's (the farther of the column's two neighbours); 'method' leaves them to the method.
            In a street most such holes are occlusions beside a car or a post, where the row's background
            can reach far across the road and the column's neighbours bound it. 'background_column' was
            chosen in every fold of a cross-validation over KITTI's scene groups (docs/tuning.md, round
            13: the FOV's D1 6.1 -> 5.9 %); the rooms are no street and keep 'background' (there the
            column lost). 'learned' (the default) closes them as 'background_column', then in a street
            each hole with a match left of it in its row takes the one of its four nearest matches that
            the shipped hole selector chooses (:mod:`app.fusion.completion.hole_selector`; KITTI's FOV
            D1 5.63 -> 5.37 % in 5-fold cross-validation over scene groups, better in every fold;
            docs/tuning.md, round 14); without a shipped selector it is 'background_column'.
        segments: outside a street, each region of the wide image measured inside the FOV continues as its
            own plane (:mod:`app.fusion.completion.segments`) over the method's fill.
    """

    method: str = "geodesic"
    planes: PlaneConfig = field(default_factory=PlaneConfig)
    geodesic: GeodesicConfig = field(default_factory=GeodesicConfig)
    fgs: FgsFillConfig = field(default_factory=FgsFillConfig)
    decay_px: float = 50.0
    plane_confidence: float = 0.1
    centre_holes: str = "learned"
    # chosen by cross-validation over scene groups (python -m app tune cv --search completion, docs/tuning.md)
    segments: SegmentConfig = field(default_factory=lambda: SegmentConfig(enabled=True, k=100.0, min_fraction=0.02,
                                                                          clip=1.2))

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InvalidInput(f"method must be one of {METHODS}, got {self.method!r}")
        if self.centre_holes not in CENTRE_HOLES:
            raise InvalidInput(f"centre_holes must be one of {CENTRE_HOLES}, got {self.centre_holes!r}")
        if not (self.decay_px > 0 and 0 <= self.plane_confidence <= 1):
            raise InvalidInput(f"invalid completion config {self}")


# StreetConfig fields added after street sides first shipped (RGBD-SHG-SIDENet and SHG-Fusion 0.6.0), with
# the value that turns each off
STREET_ADDED = {"hidden_strip": False, "smooth_rows": 0.0, "min_scale_px": 0.0}


def completion_from_record(record: dict) -> CompletionConfig:
    """The completion settings a model manifest or a training cache recorded.

    Records written before :class:`StreetConfig` existed hold no ``planes.street``; they were made without
    street sides, so those are off for them (the default would turn them on and feed such a model a prior
    it never saw). Likewise a street field added later (``STREET_ADDED``) reads, where a record lacks it,
    as the value that reproduces the street sides the record was made with, and a record without
    ``segments`` was made without segment planes."""
    planes = record.get("planes", {})
    street = {**STREET_ADDED, **planes.get("street", {"enabled": False})}
    record = {"segments": {"enabled": False}, **record, "planes": {**planes, "street": street}}
    return config_from_dict(CompletionConfig, record)
