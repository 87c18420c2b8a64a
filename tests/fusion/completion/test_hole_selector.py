"""The hole selector (app/fusion/completion/hole_selector.py): its candidates, its choice, the scale it
keeps, fitting, the shipped file's checks, and the pipeline using it in a street only."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from app.fusion.completion import hole_selector as hs
from app.geometry import TeleWideRig


def _scene(hw=(40, 120), scale=1.0):
    """A tele FOV (rows 10-30, columns 30-90) with a backdrop at d = 5 left of column 60 and a box at d = 30
    right of it, coloured differently; a hole of 6 columns (57-62) straddles the edge in rows 15-25. The
    wide image's colour follows the surfaces, so the hole's colour tells which side it belongs to."""
    rig = TeleWideRig.centred(hw, zoom=2.0)
    ys, xs = np.mgrid[:hw[0], :hw[1]]
    truth = np.where(xs < 60, 5.0, 30.0).astype(np.float32) * scale
    wide = np.where((xs < 60)[..., None], np.array([40, 60, 200], np.uint8), np.array([200, 90, 30], np.uint8))
    wide = np.ascontiguousarray(wide.astype(np.uint8))
    centre = np.where(rig.tele_mask(), truth, np.nan).astype(np.float32)
    centre[15:26, 57:63] = np.nan
    conf = np.isfinite(centre).astype(np.float32)
    return rig, wide, truth, centre, conf


def _colour_follower() -> hs.HoleSelector:
    """Weights that prefer the neighbour whose colour matches the hole's and otherwise the nearer one."""
    w = np.zeros(len(hs.FEATURES), np.float32)
    w[hs.FEATURES.index("colour difference")] = -10.0
    w[hs.FEATURES.index("log(1 + distance px)")] = -0.1
    return hs.HoleSelector(w, "test@0")


def test_candidates_are_the_four_nearest_matches_of_each_hole():
    rig, wide, truth, centre, conf = _scene()
    c = hs.candidates(wide, centre, conf, rig)
    x0, y0, _, _ = rig.tele_rect
    assert c.holes.sum() == 11 * 6 and c.features.shape == (66, 4, len(hs.FEATURES))
    ys, xs = np.nonzero(c.holes)
    i = int(np.flatnonzero((ys + y0 == 20) & (xs + x0 == 58))[0])  # a backdrop pixel of the hole
    np.testing.assert_allclose(c.values[i], [5.0, 30.0, 5.0, 5.0])  # left, right, above, below
    np.testing.assert_allclose(c.distances[i], [2, 5, 6, 6])
    assert c.available[i].all() and np.isfinite(c.features).all()


def test_the_selector_takes_the_neighbour_it_scores_highest():
    rig, wide, truth, centre, conf = _scene()
    fixed = np.where(np.isfinite(centre), centre, 5.0).astype(np.float32)  # a closing that took the backdrop
    out, out_conf = _colour_follower().close(wide, centre, conf, rig, fixed, conf)
    hole = ~np.isfinite(centre) & rig.tele_mask()
    # the hole's pixels right of column 60 are box-coloured: they take the box (right), the others the backdrop
    np.testing.assert_allclose(out[hole], truth[hole])
    assert np.all(out_conf[hole] > 0) and np.all(out_conf[hole] <= 1)
    np.testing.assert_array_equal(out[~hole], fixed[~hole])


@pytest.mark.parametrize("k", [0.1, 3.0, 20.0])
def test_the_choice_does_not_depend_on_the_disparity_scale(k):
    rig, wide, truth, centre, conf = _scene()
    shipped = hs.HoleSelector(np.linspace(-1, 1, len(hs.FEATURES)).astype(np.float32))
    base = shipped.choose(hs.candidates(wide, centre, conf, rig))
    scaled = shipped.choose(hs.candidates(wide, centre * np.float32(k), conf, rig))
    np.testing.assert_array_equal(base, scaled)


def test_fitting_learns_to_follow_the_colour():
    rig, wide, truth, centre, conf = _scene()
    c = hs.candidates(wide, centre, conf, rig)
    x0, y0, x1, y1 = rig.tele_rect
    right = hs.right_choices(c, truth[y0:y1, x0:x1])
    assert right.any(axis=1).all()
    selector = hs.HoleSelector(hs.fit_weights(c.features, c.available, right))
    pick = selector.choose(c)
    assert right[np.arange(len(pick)), pick].all()


def test_the_shipped_selector_loads_and_a_changed_file_is_refused(tmp_path):
    shipped = hs.shipped_selector()
    assert shipped is not None and shipped.tag.startswith("hole-selector@")
    newest = sorted((hs.REPO_STORE / hs.SELECTOR_DIR).glob("*/manifest.json"))[-1]
    manifest = json.loads(newest.read_text())
    assert manifest["data_terms"].startswith("KITTI") and manifest["training"]["scenes"]
    assert len(manifest["metrics"]["cv_fov_d1_hole_selector"]) == 5
    copy = tmp_path / "0.1.0"
    shutil.copytree(newest.parent, copy)
    weights = json.loads((copy / hs.WEIGHTS_FILE).read_text())
    weights["weights"][0] += 1.0
    (copy / hs.WEIGHTS_FILE).write_text(json.dumps(weights))
    with pytest.raises(ValueError, match="sha256"):
        hs.load_selector(copy)


def test_the_pipeline_uses_it_in_a_street_and_names_it(street_pair):
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry

    wide, tele, rig = street_pair
    with_it = Pipeline(ModelRegistry.empty())
    without = Pipeline(ModelRegistry.empty(), hole_selector=None)
    a = with_it.run(PipelineRequest(wide, tele, rig, "prop", StereoSource.classical))
    b = without.run(PipelineRequest(wide, tele, rig, "prop", StereoSource.classical))
    assert a.models == (with_it.hole_selector.tag,) and b.models == ()
    # it changes the FOV's holes only
    differs = ~np.isclose(a.disparity, b.disparity, equal_nan=True)
    assert not (differs & ~rig.tele_mask()).any()


def test_the_pipeline_and_the_completion_close_a_street_alike(street_pair):
    """complete_surround's own closing (a caller without the pipeline, e.g. the training cache) and the
    pipeline's memoised one give the same FOV; without a selector the pipeline closes as the column does."""
    from dataclasses import replace

    from app.fusion.classical_stereo import classical_stereo
    from app.fusion.completion import CompletionConfig, complete_surround
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry

    wide, tele, rig = street_pair
    request = PipelineRequest(wide, tele, rig, "prop", StereoSource.classical)
    prop = Pipeline(ModelRegistry.empty()).run(request)
    column = Pipeline(ModelRegistry.empty(), surround=replace(CompletionConfig(), centre_holes="background_column"))
    unselected = Pipeline(ModelRegistry.empty(), hole_selector=None).run(request)
    np.testing.assert_array_equal(unselected.disparity, column.run(request).disparity)
    centre, conf = classical_stereo(wide, tele, rig)
    own, _ = complete_surround(wide, centre, conf, rig)
    fov = rig.tele_mask()
    np.testing.assert_allclose(own[fov], prop.disparity[fov], atol=1e-5)


def test_a_store_without_the_selector_closes_by_the_column_and_says_nothing_ran(tiny_store, tmp_path, street_pair):
    """A deployment that removes classical/hole-selector from its store (e.g. to avoid KITTI's terms) gets
    round 13's fixed closing; the networks' loader never reads that folder."""
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry

    store = tmp_path / "store"
    shutil.copytree(tiny_store, store)
    shutil.rmtree(store / hs.SELECTOR_DIR)
    wide, tele, rig = street_pair
    request = PipelineRequest(wide, tele, rig, "prop", StereoSource.classical)
    with_it = Pipeline(ModelRegistry.load(tiny_store))
    without = Pipeline(ModelRegistry.load(store))
    assert with_it.hole_selector is not None and without.hole_selector is None
    assert without.run(request).models == () and with_it.run(request).models == (with_it.hole_selector.tag,)
    assert {c.name for c in ModelRegistry.load(tiny_store).cards()} == {c.name for c in ModelRegistry.load(store).cards()}


def test_the_catalogue_entry_reports_a_refused_file(tmp_path):
    store = tmp_path / "store"
    shutil.copytree(hs.REPO_STORE / hs.SELECTOR_DIR, store / hs.SELECTOR_DIR)
    good = hs.catalogue_entry(store)
    assert good["error"] is None and good["name"] == "hole-selector" and len(good["sha256"]) == 64
    weights = next((store / hs.SELECTOR_DIR).glob("*/weights.json"))
    weights.write_text(weights.read_text().replace('"weights": [', '"weights": [1.0, ', 1))
    bad = hs.catalogue_entry(store)
    assert bad["version"] == good["version"] and "sha256" in bad["error"]
    assert hs.catalogue_entry(tmp_path / "empty") is None
