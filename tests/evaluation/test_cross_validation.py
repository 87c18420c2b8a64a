"""Cross-validation over scene groups (app/evaluation/cross_validation.py) and the CV tuner's candidates."""

from __future__ import annotations

import numpy as np
import pytest

from app.evaluation.cross_validation import (
    SceneScore,
    apply_rule,
    assign_folds,
    fold_summary,
    load_scores,
    nested_selection,
    objective,
    save_scores,
    scene_counts,
)
from app.geometry import TeleWideRig


def _score(scene, kind, group, method, d1, n=100, cen=(50, None), features=None):
    cen_n, cen_d1 = cen[0], d1 // 2 if cen[1] is None else cen[1]
    counts = {"all": {"n": n, "d1": d1, "bad1": d1},
              "cen": {"n": cen_n, "d1": cen_d1, "bad1": cen_d1},
              "sur": {"n": n - cen_n, "d1": d1 - cen_d1, "bad1": d1 - cen_d1}}
    return SceneScore(scene, kind, group, method, counts, features or {})


def _scenes():
    """12 KITTI frames in 6 groups of two, 6 rooms in 3 groups, 4 ETH3D pairs in 2 places."""
    out = []
    for i in range(12):
        out.append(("kitti", f"k{i}", f"kg{i // 2}"))
    for i in range(6):
        out.append(("middlebury", f"r{i}", f"rg{i // 2}"))
    for i in range(4):
        out.append(("eth3d", f"e{i}", f"eg{i // 2}"))
    return out


def test_folds_keep_each_group_together_and_give_each_kind_its_folds():
    scores = [_score(s, k, g, "m", 10) for k, s, g in _scenes()]
    folds = assign_folds(scores, {"kitti": 3, "middlebury": 5, "eth3d": 4})
    assert set(folds) == {f"{k}/{g}" for k, _, g in _scenes()}  # one fold per group, so a group never splits
    kitti = [folds[f"kitti/kg{i}"] for i in range(6)]
    assert sorted(kitti) == [0, 0, 1, 1, 2, 2]  # 6 groups dealt round robin into 3 folds
    assert sorted(folds[f"middlebury/rg{i}"] for i in range(3)) == [0, 1, 2]  # at most one fold per group
    assert sorted(folds[f"eth3d/eg{i}"] for i in range(2)) == [0, 1]
    assert assign_folds(scores, {"kitti": 3}) == assign_folds(list(reversed(scores)), {"kitti": 3})


def test_fold_summary_pools_pixels_per_kind_and_averages_the_kinds():
    scores = [_score("k0", "kitti", "a", "m", 10, n=100), _score("k1", "kitti", "b", "m", 30, n=300),
              _score("r0", "middlebury", "c", "m", 50, n=100)]
    folds = {"kitti/a": 0, "kitti/b": 1, "middlebury/c": 0}
    s = fold_summary(scores, folds)
    assert s["kitti"]["d1_all"] == pytest.approx(100 * 40 / 400)  # pooled, not the mean of 10 % and 10 %
    assert s["kitti"]["fold_mean"] == pytest.approx(10.0) and s["kitti"]["fold_std"] == pytest.approx(0.0)
    assert s["middlebury"]["d1_all"] == pytest.approx(50.0)
    assert s["mean"]["d1_all"] == pytest.approx(30.0) == objective(scores)


def test_a_rule_picks_a_method_per_scene_from_its_features():
    scores = []
    for i, street in enumerate((True, False)):
        f = {"street": float(street)}
        scores += [_score(f"s{i}", "kitti", f"g{i}", "full", 10 if street else 60, features=f),
                   _score(f"s{i}", "kitti", f"g{i}", "prop", 20, features=f)]
    ruled = apply_rule(scores, lambda s: "full" if s.features["street"] else "prop", "auto")
    assert sorted(s.counts["all"]["d1"] for s in ruled) == [10, 20] and {s.method for s in ruled} == {"auto"}


def test_nested_selection_scores_each_choice_on_the_fold_it_did_not_see():
    rng = np.random.default_rng(0)
    scores = []
    for kind, scene, group in _scenes():
        base = int(rng.integers(20, 40))
        scores += [_score(scene, kind, group, "good", base), _score(scene, kind, group, "bad", base + 5)]
    folds = assign_folds(scores)
    picked = nested_selection(scores, {"good": "good", "bad": "bad"}, folds)
    assert picked["chosen"] == ["good"] * (max(folds.values()) + 1)
    good = fold_summary(apply_rule(scores, "good"), folds)
    assert picked["summary"]["mean"]["d1_all"] == pytest.approx(good["mean"]["d1_all"])


def test_a_candidate_that_wins_only_on_the_fold_it_is_scored_on_is_not_chosen_there():
    """Held-out scoring: 'lucky' is best on fold 0 alone and worse elsewhere, so no fold's choice is it,
    and the held-out figure of fold 0 is the other candidate's."""
    scores = []
    for i in range(4):
        scores += [_score(f"k{i}", "kitti", f"g{i}", "steady", 30), _score(f"k{i}", "kitti", f"g{i}", "lucky",
                                                                               5 if i == 0 else 60)]
    folds = {f"kitti/g{i}": i for i in range(4)}
    picked = nested_selection(scores, {"steady": "steady", "lucky": "lucky"}, folds)
    assert picked["chosen"] == ["steady"] * 4
    assert picked["summary"]["kitti"]["d1_all"] == pytest.approx(30.0)


def test_scores_round_trip_and_count_a_missing_estimate_as_wrong(tmp_path):
    rig = TeleWideRig.centred((40, 80), zoom=2.0)
    gt = np.full((40, 80), 20.0, np.float32)
    pred = gt.copy()
    pred[:, :10] = np.nan  # no estimate: wrong for D1 and bad-1
    pred[:, 10:20] += 0.5  # within both tolerances
    pred[:, 20:30] += 2.0  # D1 right, bad-1 wrong
    counts = scene_counts(pred, gt, rig)
    assert counts["all"] == {"n": 3200, "d1": 400, "bad1": 800}
    assert counts["cen"]["n"] + counts["sur"]["n"] == 3200
    scores = [SceneScore("a", "kitti", "g", "m", counts, {"street": 1.0})]
    save_scores(scores, tmp_path / "s.jsonl")
    assert load_scores(tmp_path / "s.jsonl") == scores


def test_the_hole_search_differs_from_the_defaults_in_the_closing_of_the_holes_only():
    from dataclasses import replace

    from app.fusion.completion import CompletionConfig
    from app.fusion.tune_cv import hole_candidates

    cands = hole_candidates()
    assert {c.centre_holes for c in cands.values()} == {"background", "background_column"}
    for c in cands.values():
        assert replace(c, centre_holes=CompletionConfig().centre_holes) == CompletionConfig()


def test_the_sgbm_search_starts_from_todays_settings_and_varies_only_the_searched_ones():
    from dataclasses import replace

    from app.fusion.classical_stereo import SgbmConfig
    from app.fusion.tune_cv import sgbm_candidates

    cands = sgbm_candidates()
    assert list(cands.values())[0] == SgbmConfig() and len(set(cands.values())) == len(cands)
    assert cands["sgbm: block 5"] == replace(SgbmConfig(), block_size=5)
    varied = ("block_size", "p1_per_px", "p2_per_px", "uniqueness_ratio", "lr_max_diff_px")
    for c in cands.values():  # the range, filters and padding stay today's
        assert replace(c, **{k: getattr(SgbmConfig(), k) for k in varied}) == SgbmConfig()


def test_the_modes_report_shows_the_pipelines_auto_and_goes_into_the_evaluation_markdown(tmp_path, tiny_store):
    from app.evaluation.runner import format_report
    from app.fusion.tune_cv import modes_report

    scores = []
    for kind, scene, group in _scenes():
        street = kind == "kitti"
        feats = {"street": float(street), "work_scale_px": 8.0, "fov_scale_px": 20.0}
        # auto as the pipeline answered it: full in a street (20 wrong of 100), prop elsewhere (30)
        for method, d1 in (("prop", 30), ("full", 20 if street else 60), ("rgbd_ds", 25 if street else 55),
                           ("rowfill", 50), ("auto", 20 if street else 30)):
            scores.append(_score(scene, kind, group, method, d1, features=feats))
    path = tmp_path / "modes.jsonl"
    save_scores(scores, path)
    text = modes_report(path, tiny_store)
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert rows["auto, as the pipeline answered"].split(" | ")[1].startswith("20.0")  # KITTI
    assert rows["auto, as the pipeline answered"].split(" | ")[2].startswith("30.0")  # rooms: prop
    # the tiny store's networks record no scale floor: the rule without one matches the pipeline's auto
    assert rows["street: full (no scale floor)"].split(" | ")[1:4] == rows["auto, as the pipeline answered"].split(" | ")[1:4]
    assert "chosen per fold: street: full (no scale floor)" in text
    markdown = format_report([], "python -m app evaluate ...", text)
    assert "## Cross-validated, per kind" in markdown and "auto, as the pipeline answered" in markdown


def test_the_cards_record_the_cross_validated_figures_and_where_a_mode_loses_to_prop(tmp_path, tiny_store):
    import json
    import shutil

    from app.evaluation.runner import write_cards

    store = tmp_path / "store"
    shutil.copytree(tiny_store, store)
    scores = []
    for kind, scene, group in _scenes():
        street = kind == "kitti"
        for method, d1 in (("prop", 30), ("full", 20 if street else 60), ("rgbd_ds", 25 if street else 55),
                           ("rowfill", 50), ("auto", 20 if street else 30)):
            scores.append(_score(scene, kind, group, method, d1, features={"street": float(street)}))
    path = tmp_path / "modes.jsonl"
    save_scores(scores, path)
    rows = [{"dataset": "motorcycle", "method": m, "d1_all": d, "d1_cen": 1.0, "d1_sur": 2.0, "epe_all": 1.0,
             "epe_cen": 1.0, "epe_sur": 1.0, "samples": 1} for m, d in (("full/classical", 58.1), ("prop/classical", 54.6))]
    write_cards(rows, store, "python -m app evaluate ...", path)
    manifest = json.loads(next((store / "shg-fusion").glob("*/manifest.json")).read_text())
    cv = manifest["metrics"]["cross_validated"]
    assert set(cv["modes"]) == {"prop", "full", "auto"}  # the modes that run SHG-Fusion, and prop
    assert cv["modes"]["full"]["kitti"]["d1_all"] == 20.0 and cv["modes"]["full"]["middlebury"]["d1_all"] == 60.0
    assert cv["loses_to_prop_on"] == {"full": ["eth3d", "middlebury"], "auto": []}
    card = next((store / "shg-fusion").glob("*/MODEL_CARD.md")).read_text()
    assert "| `full` | 20.0 (20.0 / 20.0), 20.0 ± 0.0" in card and "| 58.1 |" in card
    assert "`full` loses to `prop` (by more than 0.5 points) on: ETH3D, Middlebury rooms" in card
    # a network no scored mode runs records no figures (MT-TW-SMNet: stereo=learned is not cross-validated)
    mt = json.loads(next((store / "mt-tw-smnet").glob("*/manifest.json")).read_text())
    assert "cross_validated" not in mt["metrics"]


def test_the_recipe_report_uses_the_held_out_recipe_only_where_it_wins_and_only_on_scenes_both_scored(tmp_path, tiny_store):
    """A recipe that wins on small-scale scenes and loses on rooms: the nested choice answers the small
    scales with it and the rooms with prop; a scene the recipe did not score (held out by no fold) is left out."""
    from app.fusion.tune_cv import RECIPE_DS, RECIPE_FULL, recipe_report

    modes, recipe = [], []
    for kind, scene, group in _scenes() + [("kitti", "k_trained", "kg_trained")]:
        street = kind == "kitti"
        scale = {"kitti": 8.0, "middlebury": 20.0, "eth3d": 1.5}[kind]
        feats = {"street": float(street), "work_scale_px": scale, "fov_scale_px": 2 * scale}
        for method, d1 in (("prop", 30), ("full", 20 if street else 60), ("auto", 20 if street else 30)):
            modes.append(_score(scene, kind, group, method, 90 if scene == "k_trained" else d1, features=feats))
        if scene != "k_trained":
            for method, d1 in ((RECIPE_DS, {"kitti": 25, "middlebury": 40, "eth3d": 10}[kind]), (RECIPE_FULL, 45)):
                recipe.append(_score(scene, kind, group, method, d1, features=feats))
    path = tmp_path / "modes.jsonl"
    save_scores(modes, path)
    text = recipe_report(recipe, path, tiny_store)
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ")[1:4] for line in text.splitlines() if line.startswith("| ")}
    small = f"street at the floor: full; below 2 working px: {RECIPE_DS}; else prop"
    # KITTI full (without the frame the recipe did not score, 90 % wrong), rooms prop, ETH3D the recipe
    assert [c.split()[0] for c in rows[small]] == ["20.0", "30.0", "10.0"]
    assert [c.split()[0] for c in rows[RECIPE_DS]] == ["25.0", "40.0", "10.0"]
    assert [c.split()[0] for c in rows[f"street at the floor: {RECIPE_DS}, else prop"]] == ["25.0", "30.0", "30.0"]
    assert [c.split()[0] for c in rows["nested choice (held-out folds)"]] == ["20.0", "30.0", "10.0"]
    assert text.count(small) >= 2  # in the table and chosen in the folds
