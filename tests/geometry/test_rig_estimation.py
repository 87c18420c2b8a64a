"""rig=auto: the tele's scale, roll and vertical offset recovered from real pairs whose tele was perturbed
as a phone's is, the horizontal offset taken from the client or proved by the scene, and unreliable
estimates refused with a reason."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.geometry import RigError, TeleWideRig
from app.geometry.errors import RigUnreliable
from app.geometry.homography import apply_map, map_centre_scale_rotation, map_rect_px, tele_centre_px
from app.geometry.rig_estimation import (RigEstimationConfig, auto_rig, estimate_rig, require_reliable,
                                         resolve_rig)
from app.geometry.rig_estimation.fitting import _infinity_shift_px
from app.geometry.tele_mapping import perturbed_map, render_tele, rig_tele_to_wide

REALSTEREO = Path(__file__).resolve().parents[3] / "shared" / "realstereo"


@pytest.fixture(scope="module")
def motorcycle():
    """(wide, right, gt, nominal rig): Middlebury Motorcycle as the paper builds it (tele = the right
    image's centred half-size crop, one tele pixel per wide pixel)."""
    from app.training.datasets import motorcycle_sample
    from skimage.data import stereo_motorcycle

    s = motorcycle_sample()
    return s.wide, np.ascontiguousarray(stereo_motorcycle()[1]), s.disparity, s.rig


def _errors(est, H_true, tele_hw):
    _, s_true, r_true = map_centre_scale_rotation(H_true, tele_hw)
    t, e = map_rect_px(H_true, tele_hw), est.rect_px
    return est.scale / s_true - 1, est.rotation_deg - r_true, e[1] - t[1], e[3] - t[3]


def _assert_within_targets(est, H_true, tele_hw):
    """The issue's targets: scale within 0.2 %, roll within 0.05 deg, top and bottom edges within 1 px."""
    ds, dr, dt, db = _errors(est, H_true, tele_hw)
    assert est.reliable, est.reason
    assert abs(ds) <= 0.002 and abs(dr) <= 0.05 and abs(dt) <= 1 and abs(db) <= 1, (ds, dr, dt, db)


@pytest.mark.parametrize("scale, rot, dy_frac", [(1.05, 1.0, 0.05), (0.95, -1.0, -0.05), (1.02, -0.4, 0.03),
                                                 (1.0, 0.0, 0.0)])
def test_scale_roll_and_vertical_offset_are_recovered_on_motorcycle(motorcycle, scale, rot, dy_frac):
    wide, right, _, nominal = motorcycle
    H = perturbed_map(nominal, scale, rot, dy_frac * nominal.rect_hw[0])
    tele = render_tele(right, H, nominal.tele_hw) if scale != 1.0 else np.ascontiguousarray(right[nominal.slices])
    est = estimate_rig(wide, tele, nominal)
    _assert_within_targets(est, H, nominal.tele_hw)
    assert est.model == "similarity" and est.x_source == "nominal"
    assert est.inliers >= 60 and est.residual_px < 0.3
    # the horizontal centre is the nominal one, exactly: it is not observable from one pair
    assert est.centre_px[0] == pytest.approx(map_centre_scale_rotation(H, nominal.tele_hw)[0][0], abs=1e-6)


@pytest.mark.skipif(not REALSTEREO.is_dir(), reason="../shared/realstereo is not here")
@pytest.mark.parametrize("scene", ["kitti2012_000004", "middlebury2003_cones"])
def test_real_pairs_give_the_same_answer_whatever_the_perturbation(scene):
    """Real datasets' rectification leaves row errors of the targets' size (docs/rig.md), so the truth of
    a perturbed pair is the perturbation applied to the unperturbed pair's own rig."""
    from app.training.datasets import read_rgb
    from app.training.realstereo import read_real_scene, read_scene_table

    sc = next(s for s in read_scene_table(REALSTEREO) if s.name == scene)
    sample = read_real_scene(REALSTEREO, sc)
    right = read_rgb(REALSTEREO / scene / "right.png")
    nominal = sample.rig
    own = estimate_rig(sample.wide, sample.tele, nominal)
    assert own.reliable, own.reason
    H = perturbed_map(nominal, 1.035, -0.7, -0.04 * nominal.rect_hw[0])
    est = estimate_rig(sample.wide, render_tele(right, H, nominal.tele_hw), nominal)
    _assert_within_targets(est, own.H @ np.linalg.inv(rig_tele_to_wide(nominal)) @ H, nominal.tele_hw)


def test_a_vertical_misalignment_that_breaks_sgbm_is_removed(motorcycle):
    from app.evaluation.metrics import evaluate_map
    from app.fusion.classical_stereo import classical_stereo

    wide, right, gt, nominal = motorcycle
    perfect = evaluate_map(classical_stereo(wide, np.ascontiguousarray(right[nominal.slices]), nominal)[0], gt,
                           nominal)["d1_cen"]
    tele = render_tele(right, perturbed_map(nominal, shift_y_px=3.0), nominal.tele_hw)
    shifted = evaluate_map(classical_stereo(wide, tele, nominal)[0], gt, nominal)["d1_cen"]
    rig, rectified, est = auto_rig(wide, tele, nominal)
    fixed = evaluate_map(classical_stereo(wide, rectified, rig)[0], gt, rig)["d1_cen"]
    assert rig.estimate is est and rig.tele_rect[1] == nominal.tele_rect[1] + 3
    assert shifted > perfect + 15, (perfect, shifted)
    assert fixed < perfect + 2, (perfect, shifted, fixed)


def _flat_pair(hw=(240, 480), seed=3, wide_shift_x=0.0):
    """A textured plane at infinity (disparity 0): the right view is the wide view."""
    rng = np.random.default_rng(seed)
    wide = cv2.resize(rng.integers(0, 255, (hw[0] // 4, hw[1] // 4, 3), dtype=np.uint8), (hw[1], hw[0]),
                      interpolation=cv2.INTER_CUBIC)
    return wide, TeleWideRig.centred(hw, 2.0, tele_hw=(hw[0] // 2, hw[1] // 2))


def test_points_at_infinity_prove_a_wrong_horizontal_offset_and_nothing_else_does():
    wide, nominal = _flat_pair()
    # the tele really sits 8 px left of the nominal centre: seen with the nominal offset, every point
    # would need a disparity of -8 px, which no point can have
    left = estimate_rig(wide, render_tele(wide, perturbed_map(nominal, shift_x_px=-8.0), nominal.tele_hw), nominal)
    true_cx = map_centre_scale_rotation(perturbed_map(nominal, shift_x_px=-8.0), nominal.tele_hw)[0][0]
    assert left.reliable and left.x_source == "scene"
    assert left.centre_px[0] == pytest.approx(true_cx, abs=0.6)
    # 8 px to the right instead: a plane at disparity 8 would look the same, so the nominal offset stays
    right = estimate_rig(wide, render_tele(wide, perturbed_map(nominal, shift_x_px=8.0), nominal.tele_hw), nominal)
    assert right.reliable and right.x_source == "nominal"
    assert right.centre_px[0] == pytest.approx(true_cx + 8.0, abs=1e-6)


def test_the_clients_horizontal_offset_is_used():
    wide, nominal = _flat_pair()
    H = perturbed_map(nominal, 1.03, 0.5, 4.0, shift_x_px=11.0)
    x0 = map_rect_px(H, nominal.tele_hw)[0]  # the left edge at infinity, as a calibration would give it
    est = estimate_rig(wide, render_tele(wide, H, nominal.tele_hw), nominal, tele_x0_px=x0)
    assert est.x_source == "client"
    assert est.centre_px[0] == pytest.approx(map_centre_scale_rotation(H, nominal.tele_hw)[0][0], abs=0.2)
    _assert_within_targets(est, H, nominal.tele_hw)


def test_scattered_negative_disparities_prove_nothing_a_cluster_does():
    cfg = RigEstimationConfig()
    rng = np.random.default_rng(0)
    scene = rng.uniform(3, 60, 300)
    mismatches = rng.uniform(-70, -3, 12)  # wrong copies of repeated structures along a row
    assert _infinity_shift_px(np.concatenate([scene, mismatches]), cfg) is None
    far = rng.normal(-6.0, 0.4, 40)  # the sky, seen 6 px too far right
    assert _infinity_shift_px(np.concatenate([scene, mismatches, far]), cfg) == pytest.approx(-6.0, abs=0.3)


def test_keystone_is_fitted_as_a_homography(motorcycle):
    wide, right, _, nominal = motorcycle
    th, tw = nominal.tele_hw
    uc, vc = tele_centre_px(nominal.tele_hw)
    centre = np.array([[1, 0, -uc], [0, 1, -vc], [0, 0, 1.0]])
    keystone = np.linalg.inv(centre) @ np.array([[1, 0, 0], [0, 1, 0], [5e-5, 2.5e-5, 1.0]]) @ centre
    H = perturbed_map(nominal, 1.02, 0.3, 3.0) @ keystone
    est = estimate_rig(wide, render_tele(right, H, nominal.tele_hw), nominal)
    assert est.reliable and est.model == "homography"
    u, v = np.array([0.0, tw - 1, tw - 1, 0]), np.array([0.0, 0, th - 1, th - 1])
    assert np.abs(apply_map(est.H, u, v)[1] - apply_map(H, u, v)[1]).max() < 1.0


def test_textureless_or_unrelated_images_are_refused_with_a_reason(motorcycle):
    wide, right, _, nominal = motorcycle
    grey = np.full_like(wide, 128)
    flat = estimate_rig(grey, np.full((nominal.tele_hw[0], nominal.tele_hw[1], 3), 128, np.uint8), nominal)
    assert not flat.reliable and "textureless" in flat.reason
    with pytest.raises(RigUnreliable, match="tele_rect"):
        require_reliable(flat)
    other = _flat_pair(wide.shape[:2], seed=9)[0]
    unrelated = estimate_rig(wide, np.ascontiguousarray(other[nominal.slices]), nominal)
    assert not unrelated.reliable and unrelated.reason
    with pytest.raises(RigUnreliable, match="rig=auto could not locate the tele"):
        auto_rig(wide, np.ascontiguousarray(other[nominal.slices]), nominal)


def test_resolve_rig_is_the_nominal_rig_unless_asked(motorcycle):
    wide, right, _, nominal = motorcycle
    tele = np.ascontiguousarray(right[nominal.slices])
    plain = resolve_rig(wide, tele, 2.0)
    assert plain.tele is tele and plain.rig == nominal and plain.source == "centred"
    assert resolve_rig(wide, tele, tele_rect=nominal.tele_rect).source == "rect"
    with pytest.raises(RigError, match="needs rig=auto"):
        resolve_rig(wide, tele, tele_x0_px=100.0)
    auto = resolve_rig(wide, render_tele(right, perturbed_map(nominal, 1.03, 0.5, -6.0), nominal.tele_hw),
                       mode="auto")
    d = json.loads(json.dumps(auto.to_dict(), allow_nan=False))
    assert d["source"] == "auto" and d["rect"] == list(auto.rig.tele_rect) and d["inliers"] >= 60
    assert d["zoom"] == pytest.approx(nominal.zoom / 1.03, rel=0.002) and d["rotation_deg"] == pytest.approx(0.5, abs=0.05)
    assert auto.rig.estimate is not None and auto.rig == TeleWideRig.from_rect(nominal.wide_hw, auto.rig.tele_rect,
                                                                               auto.rig.tele_hw)
