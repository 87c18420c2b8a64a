"""The estimate itself: the features matched in two passes, the rows fitted and measured to a fraction of
a pixel, the model chosen, the horizontal offset settled and the limits checked."""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from app.geometry.errors import RigError
from app.geometry.homography import tele_centre_px
from app.geometry.rig import TeleWideRig
from app.geometry.rig_estimate import RigEstimate
from app.geometry.rig_estimation.config import RigEstimationConfig
from app.geometry.rig_estimation.features import _features, _grey, _match, _refine_subpixel, _window_mask
from app.geometry.rig_estimation.fitting import (_fit_keystone, _infinity_shift_px, _keystone_map, _keystone_rows,
                                                 _ransac_rows, _refine_rows, _rms, _row_sigmas, _similarity_map)
from app.geometry.rig_estimation.verification import unreliable_reasons
from app.geometry.tele_mapping import rig_tele_to_wide


def estimate_rig(wide: np.ndarray, tele: np.ndarray, prior: TeleWideRig, tele_x0_px: float | None = None,
                 config: RigEstimationConfig = RigEstimationConfig(), x_from_client: bool = False) -> RigEstimate:
    """The tele-to-wide map of a pair, from its features (:mod:`app.geometry.rig_estimation` has the model).

    Args:
        wide: (H, W, 3) or (H, W) uint8 wide image; (H, W) = prior.wide_hw.
        tele: (h, w, 3) or (h, w) uint8 tele image; (h, w) = prior.tele_hw.
        prior: the nominal rig (centred from the zoom, or the client's tele_rect): the search is centred
            on it and, unless ``tele_x0_px`` is given, its horizontal centre is the horizontal offset.
        tele_x0_px: the left edge of the tele FOV at infinity, wide px (a calibration), or None.
        x_from_client: the prior itself came from the client (its tele_rect), so x_source says 'client'.
    Returns:
        a :class:`RigEstimate`, ``reliable`` False with a ``reason`` when a limit fails (never raises for
        that; :func:`require_reliable` does).
    """
    t0 = time.perf_counter()
    if wide.shape[:2] != tuple(prior.wide_hw) or tele.shape[:2] != tuple(prior.tele_hw):
        raise RigError(f"images {wide.shape[:2]} / {tele.shape[:2]} do not match the prior rig "
                       f"{prior.wide_hw} / {prior.tele_hw}")
    Hh, W = prior.wide_hw
    th, tw = prior.tele_hw
    uc, vc = tele_centre_px(prior.tele_hw)
    H0 = rig_tele_to_wide(prior)
    s0 = float(H0[0, 0])
    cx0, cy0 = H0[0, 2] + s0 * uc, H0[1, 2] + s0 * vc
    if tele_x0_px is not None:  # the left edge at infinity; the centre follows from the width
        cx0 = float(tele_x0_px) - 0.5 + s0 * tw / 2.0
    rh, rw = s0 * th, s0 * tw

    # Tele keypoints at about wide scale, so the descriptors compare like with like.
    gt = _grey(tele)
    f = min(1.0, s0)
    small = cv2.resize(gt, (max(8, round(tw * f)), max(8, round(th * f))), interpolation=cv2.INTER_AREA) \
        if f < 0.9 else gt
    kx, ky = small.shape[1] / tw, small.shape[0] / th  # keypoint-image px per tele px
    pt, dt, strength = _features(small, config, config.max_features_tele)
    u, v = (pt[:, 0] + 0.5) / kx - 0.5, (pt[:, 1] + 0.5) / ky - 0.5
    du, dv = u - uc, v - vc

    # Wide keypoints only where the tele can land.
    gw = _grey(wide)
    my = config.search_shift_frac * rh + config.search_scale * rh / 2 + math.sin(
        math.radians(config.search_rotation_deg)) * rw / 2 + 2
    mx = config.search_shift_frac * rw + config.search_scale * rw / 2 + 2
    ya, yb = max(0, int(cy0 - rh / 2 - my)), min(Hh, int(math.ceil(cy0 + rh / 2 + my)) + 1)
    xa, xb = max(0, int(cx0 - rw / 2 - mx)), min(W, int(math.ceil(cx0 + rw / 2 + mx + config.max_disparity_frac * W)) + 1)
    # detect on the crop only (a mask would still scan the whole image), then back to wide pixels
    pw, dw, _ = _features(np.ascontiguousarray(gw[ya:yb, xa:xb]), config, config.max_features_wide)
    pw = pw + np.array([xa, ya], np.float64)
    order = np.argsort(pw[:, 1], kind="stable")  # sorted by row: each matching window is an index range
    pw = pw[order]
    dw = dw[order] if dw is not None else None

    def failed(reason: str, matches: int = 0, inliers: int = 0) -> RigEstimate:
        return RigEstimate(tuple(H0.ravel()), tuple(prior.wide_hw), tuple(prior.tele_hw), "similarity",
                           "client" if (x_from_client or tele_x0_px is not None) else "nominal", matches, inliers,
                           math.inf, math.inf, {}, False, reason, (time.perf_counter() - t0) * 1000)

    if len(pt) < config.min_inliers or len(pw) < config.min_inliers:
        return failed(f"only {min(len(pt), len(pw))} features in the "
                      f"{'tele' if len(pt) < len(pw) else 'wide'} image (at least {config.min_inliers} "
                      "needed): the images look textureless, too dark, too blurred or too small")

    # First pass: the window the search ranges allow around the nominal rig.
    xp, yp = cx0 + s0 * du, cy0 + s0 * dv
    gate_y = config.search_shift_frac * rh + config.search_scale * np.abs(s0 * dv) + math.sin(
        math.radians(config.search_rotation_deg)) * np.abs(s0 * du) + 2
    gate_x = config.search_shift_frac * rw + config.search_scale * np.abs(s0 * du) + 2
    max_dx = config.max_disparity_frac * W
    # Only the strongest tele keypoints in this wide window: enough for RANSAC's three parameters, and
    # the window's pairs are most of the matching's cost. All of them come back in the narrow second pass.
    first = np.sort(np.argsort(-strength, kind="stable")[:config.first_pass_tele])
    mask = np.zeros((len(pt), len(pw)), np.uint8)
    mask[first] = _window_mask(xp[first], yp[first], gate_y[first], gate_x[first], max_dx, pw[:, 0], pw[:, 1])
    ti, wi = _match(dt, dw, mask, config)
    if len(ti) < config.min_inliers:
        return failed(f"only {len(ti)} distinctive feature matches between the tele and the wide image (at least "
                      f"{config.min_inliers} needed): textureless images, or not a wide/tele pair of one scene",
                      len(ti))
    inl = _ransac_rows(du[ti], dv[ti], pw[wi, 1], s0, config)
    if inl.sum() < 3:
        return failed("no scale, roll and vertical offset inside the search ranges explains the matches",
                      len(ti))
    p, inl = _refine_rows(du[ti], dv[ti], pw[wi, 1], inl, config.inlier_px)

    # Second pass: re-match inside a narrow band around the first fit, where far fewer wrong candidates
    # compete in the ratio test; the fit is then redone on those matches.
    band_px = np.full(len(du), config.rematch_px)
    ti2, wi2 = _match(dt, dw, _window_mask(xp, p[0] * du + p[1] * dv + p[2], band_px, gate_x, max_dx, pw[:, 0],
                                           pw[:, 1]), config)
    if len(ti2) >= len(ti) * 0.5 and len(ti2) >= config.min_inliers:
        ti, wi = ti2, wi2
        inl = np.abs(pw[wi, 1] - (p[0] * du[ti] + p[1] * dv[ti] + p[2])) <= config.inlier_px
        if inl.sum() >= 3:
            p, inl = _refine_rows(du[ti], dv[ti], pw[wi, 1], inl, config.inlier_px)
    mu, mv, my_, mx_ = du[ti], dv[ti], pw[wi, 1], pw[wi, 0]
    kp_inl = inl
    S = np.array([[1 / kx, 0, 0.5 / kx - 0.5], [0, 1 / ky, 0.5 / ky - 0.5], [0, 0, 1.0]])  # keypoint image -> tele

    # Sub-pixel rows for the matches near the keypoint fit. The band is wider than the inlier threshold
    # so that a tele the similarity cannot express (keystone) still has its outer points in it.
    fu, fv, fy, thr = mu, mv, my_, config.inlier_px
    band = np.abs(my_ - (p[0] * mu + p[1] * mv + p[2])) <= config.model_band_px

    looked = {"tried": 0, "alike": 0}

    def refined(H_tele: np.ndarray, idx: np.ndarray):
        # patches come from the tele at about wide scale (its keypoint image), so they are not aliased
        y_ref, ok = _refine_subpixel(gw, small, H_tele @ S, pt[ti][idx], pw[wi][idx], config)
        looked.update(tried=len(idx), alike=int(ok.sum()))
        return (mu[idx][ok], mv[idx][ok], y_ref[ok]) if ok.sum() >= config.min_inliers else None

    sel = np.flatnonzero(band)
    if len(sel) > config.max_refined:  # an even spread over the tele's rows keeps scale and roll pinned
        sel = sel[np.argsort(mv[sel])][np.linspace(0, len(sel) - 1, config.max_refined).astype(int)]
    if len(sel) < config.min_inliers:
        return failed(f"only {len(sel)} matches lie near one rig (at least {config.min_inliers} needed): "
                      "textureless or repetitive images, or not a wide/tele pair of one scene", len(ti), len(sel))
    if config.refine:
        got = refined(_similarity_map(p, cx0, prior.tele_hw), sel)
        if got is not None:
            (fu, fv, fy), thr = got, config.refined_inlier_px
    start = np.abs(fy - (p[0] * fu + p[1] * fv + p[2])) <= max(thr, config.inlier_px)
    if start.sum() < 3:
        return failed("the matches' rows disagree once measured to a fraction of a pixel", len(ti), int(start.sum()))
    p, fin = _refine_rows(fu, fv, fy, start, thr)
    sim_rms = _rms((fy - (p[0] * fu + p[1] * fv + p[2]))[fin])

    # A homography with keystone only when the similarity leaves a large structured residual: the
    # homography fits the same points clearly better (an F test on their robust costs, since two more
    # parameters always fit a little better) and moves a tele corner's row by enough to matter to SGBM.
    model, q = "similarity", None
    k, kin = _fit_keystone(fu, fv, fy, p, thr)
    if kin.sum() >= config.min_inliers:
        k_rms = _rms((fy - _keystone_rows(k, fu, fv))[kin])
        cost_s = float(np.minimum((fy - (p[0] * fu + p[1] * fv + p[2])) ** 2, thr ** 2).sum())
        cost_k = float(np.minimum((fy - _keystone_rows(k, fu, fv)) ** 2, thr ** 2).sum())
        f_stat = (cost_s - cost_k) / 2 / max(cost_k / max(len(fy) - 5, 1), 1e-12)
        cu = np.array([-1.0, 1.0, 1.0, -1.0]) * (tw - 1) / 2
        cv = np.array([-1.0, -1.0, 1.0, 1.0]) * (th - 1) / 2
        corner_px = float(np.abs(_keystone_rows(k, cu, cv) - (p[0] * cu + p[1] * cv + p[2])).max())
        if f_stat >= config.keystone_min_f and corner_px >= config.keystone_min_px and k_rms < sim_rms:
            model, q = "homography", k
            if config.refine:  # the outer rows again, now measured through the keystone map
                got = refined(_keystone_map(k, cx0, prior.tele_hw), sel)
                if got is not None:
                    fu, fv, fy = got
                    q, kin = _fit_keystone(fu, fv, fy, k, thr)
    if q is None:
        rms, n_inl, inl_u, inl_v = sim_rms, int(fin.sum()), fu[fin], fv[fin]
    else:
        rms = _rms((fy - _keystone_rows(q, fu, fv))[kin])
        n_inl, inl_u, inl_v = int(kin.sum()), fu[kin], fv[kin]
    s = math.hypot(p[0], p[1])
    sigma = _row_sigmas(inl_u, inl_v, rms, prior.tele_hw, s)
    coverage = min(float(np.ptp(inl_u)) / tw, float(np.ptp(inl_v)) / th) if n_inl >= 2 else 0.0

    # The horizontal offset: the client's or the nominal one, unless points at infinity disprove it.
    x_source = "client" if (x_from_client or tele_x0_px is not None) else "nominal"
    cx = cx0 if tele_x0_px is None else float(tele_x0_px) - 0.5 + s * tw / 2.0
    shift = _infinity_shift_px(mx_[kp_inl] - (cx + p[1] * mu[kp_inl] - p[0] * mv[kp_inl]), config)
    if shift is not None:
        cx += shift
        x_source = "scene"
    H = _similarity_map(p, cx, prior.tele_hw) if q is None else _keystone_map(q, cx, prior.tele_hw)

    reasons = unreliable_reasons(config, thr, looked, n_inl, rms, model, coverage, sigma)
    return RigEstimate(tuple(float(v) for v in H.ravel()), tuple(prior.wide_hw), tuple(prior.tele_hw), model,
                       x_source, int(len(ti)), n_inl, rms, sim_rms, sigma, not reasons, "; ".join(reasons),
                       (time.perf_counter() - t0) * 1000)
