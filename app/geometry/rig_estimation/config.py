"""How the tele is found and when the answer is trusted: :class:`RigEstimationConfig`."""

from __future__ import annotations

from dataclasses import dataclass

from app.geometry.errors import RigError


DETECTORS = ("orb", "sift")


@dataclass(frozen=True)
class RigEstimationConfig:
    """How the tele is found and when the answer is trusted. Sizes in wide pixels unless named otherwise.

    The reliability limits were chosen on the real train split of ``../shared/realstereo`` with perturbed
    rigs (benchmarks/rig_bench.py --split train; docs/rig.md), never on the validation scenes.

    Attributes:
        detector: 'orb' (fast, the default) or 'sift'.
        max_features_wide, max_features_tele: keypoints kept per image.
        first_pass_tele: the strongest tele keypoints matched in the wide first-pass window.
        fast_threshold: ORB's FAST threshold; lower finds corners in flatter images.
        orb_levels: ORB's pyramid levels. One is enough: the tele is first resampled to the wide scale,
            and the search ranges stay well inside what one level's descriptors tolerate.
        ratio: Lowe's ratio test between the best and second-best descriptor distance in the window.
        max_hamming: an ORB match alone in its window is kept when its distance is at most this (bits).
        search_scale: the true zoom may differ from the nominal one by this fraction.
        search_rotation_deg: the largest roll searched.
        search_shift_frac: the largest vertical and horizontal offset searched, as a fraction of the
            nominal rectangle's height (vertical) and width (horizontal).
        max_disparity_frac: the largest disparity searched, as a fraction of the wide width.
        ransac_iterations, seed: RANSAC draws of three matches, seeded so an answer is repeatable.
        inlier_px: a match is consistent when its vertical residual is at most this.
        rematch_px: half-height of the narrow window of the second matching pass.
        refine: correlate patches around the consistent matches for sub-pixel rows (at most
            ``max_refined`` of them, spread over the tele image).
        patch_radius, patch_search: the patch half-side and the search half-range of that step (px).
        patch_min_std, patch_min_ncc: a patch flatter than this grey-level std, or a correlation peak
            below this, is not used.
        refined_inlier_px: the consistency threshold on the sub-pixel rows.
        model_band_px: matches within this of the first (keypoint) fit are measured to sub-pixel rows and
            can decide between the similarity and the homography.
        keystone_min_f, keystone_min_px: the homography is chosen when its F statistic against the
            similarity (robust costs on the same points) is at least this and it moves a tele corner's row
            by at least this many px.
        min_coverage: the consistent matches must span at least this share of the tele's width and height.
        patch_min_curvature_ratio: the correlation peak's flatter direction must curve at least this
            much of its steeper one (else the patch is an edge, ambiguous along itself).
        min_inliers: fewer consistent matches than this is no estimate.
        max_residual_px: the RMS vertical residual of the consistent matches above which it is refused.
        max_edge_sigma_px, max_scale_sigma, max_rotation_sigma_deg: the largest predicted 1-sigma error of
            the rectangle's top and bottom edges (wide px), of the scale (relative) and of the roll.
        infinity_min_matches, infinity_share, infinity_cluster_px: a cluster of at least this many and
            this share of the consistent matches, within this many px of each other, at the low end of
            the disparities, is the far scene (:func:`_infinity_shift_px`).
        infinity_tolerance_px: a cluster above minus this proves nothing (keypoints are whole pixels).
        keep_nominal_px: an estimate that moves no tele corner by more than this from the nominal rig keeps
            the nominal rig and the tele as it is (:func:`auto_rig`): resampling would cost more than it fixes.
    """

    detector: str = "orb"
    max_features_wide: int = 1500
    max_features_tele: int = 1000
    first_pass_tele: int = 300
    fast_threshold: int = 8
    orb_levels: int = 1
    ratio: float = 0.85
    max_hamming: int = 48
    search_scale: float = 0.08
    search_rotation_deg: float = 2.0
    search_shift_frac: float = 0.10
    max_disparity_frac: float = 0.3
    ransac_iterations: int = 300
    seed: int = 0
    inlier_px: float = 1.0
    rematch_px: float = 2.0
    refine: bool = True
    max_refined: int = 400
    patch_radius: int = 5
    patch_search: int = 3
    patch_min_std: float = 4.0
    patch_min_ncc: float = 0.7
    refined_inlier_px: float = 0.5
    model_band_px: float = 3.0
    keystone_min_f: float = 30.0
    keystone_min_px: float = 1.5
    min_coverage: float = 0.3
    patch_min_curvature_ratio: float = 0.2
    min_inliers: int = 30
    max_residual_px: float = 0.35
    max_edge_sigma_px: float = 0.3
    max_scale_sigma: float = 0.001
    max_rotation_sigma_deg: float = 0.03
    infinity_min_matches: int = 10
    infinity_share: float = 0.05
    infinity_cluster_px: float = 2.0
    infinity_tolerance_px: float = 1.5
    keep_nominal_px: float = 0.5

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise RigError(f"detector must be one of {', '.join(DETECTORS)}, got {self.detector!r}")
        if not (0 < self.ratio <= 1 and self.inlier_px > 0 and self.min_inliers >= 3):
            raise RigError(f"invalid rig estimation config {self}")
