"""Verification: the limits an estimate must pass to be trusted, and the refusal of one that fails them."""

from __future__ import annotations

from app.geometry.errors import RigUnreliable
from app.geometry.rig_estimate import RigEstimate
from app.geometry.rig_estimation.config import RigEstimationConfig


def unreliable_reasons(config: RigEstimationConfig, thr: float, looked: dict[str, int], n_inl: int, rms: float,
                       model: str, coverage: float, sigma: dict[str, float]) -> list[str]:
    """Why an estimate cannot be trusted, one reason per limit of ``config`` it fails (none: reliable).

    Args:
        thr: the inlier threshold the final fit used (``refined_inlier_px`` once the sub-pixel rows were
            measured); looked: {'tried', 'alike'}, the matched points whose patches were compared and those
            that looked alike; n_inl: the final fit's inliers; rms: their residual, wide px; model:
            'similarity' or 'homography'; coverage: the share of the tele's width or height they span;
            sigma: the predicted 1-sigma errors (:class:`~app.geometry.rig_estimate.RigEstimate`).
    """
    reasons = []
    if config.refine and thr != config.refined_inlier_px and looked["tried"]:
        reasons.append(f"only {looked['alike']} of {looked['tried']} matched points look alike up close (patch "
                       f"correlation at least {config.patch_min_ncc:g}; {config.min_inliers} needed): the tele "
                       "image does not seem to show this scene")
    if n_inl < config.min_inliers:
        reasons.append(f"only {n_inl} matches agree on one rig (at least {config.min_inliers} needed): "
                       "textureless or repetitive images, or not a wide/tele pair of one scene")
    if rms > config.max_residual_px:
        reasons.append(f"the best {model} leaves a vertical residual of {rms:.2f} px (limit "
                       f"{config.max_residual_px:g} px): the pair does not look rectified")
    if coverage < config.min_coverage:
        reasons.append(f"the matches that agree span only {100 * coverage:.0f} % of the tele image's width or "
                       f"height (at least {100 * config.min_coverage:.0f} % needed): the rig outside them is a guess")
    if sigma["edge_px"] > config.max_edge_sigma_px or sigma["scale"] > config.max_scale_sigma or \
            sigma["rotation_deg"] > config.max_rotation_sigma_deg:
        reasons.append(f"the matches do not pin the rig down (predicted error of the tele's top/bottom edges "
                       f"{sigma['edge_px']:.2f} px, of its scale {100 * sigma['scale']:.2f} %, of its roll "
                       f"{sigma['rotation_deg']:.3f} deg; limits {config.max_edge_sigma_px:g} px, "
                       f"{100 * config.max_scale_sigma:g} %, {config.max_rotation_sigma_deg:g} deg): too few of them, "
                       "or bunched in one part of the tele image")
    return reasons


def require_reliable(estimate: RigEstimate) -> RigEstimate:
    """The estimate itself, or :class:`RigUnreliable` saying why it cannot be trusted and what to do."""
    if estimate.reliable:
        return estimate
    raise RigUnreliable(f"rig=auto could not locate the tele image in the wide image reliably: {estimate.reason}. "
                        "Pass the tele FOV explicitly with tele_rect=x0,y0,x1,y1 (wide pixels), or leave rig "
                        "unset to use the centred W/zoom x H/zoom rectangle")
