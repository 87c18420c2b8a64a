"""Choices made by cross-validation over scene groups of the real stereo folder, scored per kind.

    python -m app tune cv --root ../shared/realstereo --search completion   # the completion's segment planes
    python -m app tune cv --root ../shared/realstereo --search holes        # closing the tele FOV's holes
    python -m app tune cv --root ../shared/realstereo --search sgbm         # SGBM's settings
    python -m app tune cv --root ../shared/realstereo --search modes        # prop, full and auto's rule
    python -m app tune cv --root ../shared/realstereo --search recipe --run-dir runs/cv_rgbd_allkinds \
        --modes-scores runs/cv/modes.jsonl                                  # a cross-validated training recipe

Every real scene (KITTI streets, Middlebury rooms, ETH3D) is answered by every candidate, and its
per-region counts go to a JSON-lines file as they come (``--out``), so an interrupted search resumes where
it stopped. The report is :mod:`app.evaluation.cross_validation`'s: each candidate's D1 per kind with the
spread over folds, and the candidate a nested selection picks per fold with what that choice reaches on
the folds it did not see.

* ``completion``: ``prop`` under each candidate :class:`CompletionConfig`, from one SGBM run per scene
  (:meth:`Pipeline.prop_variants`); no network.
* ``holes``: ``prop`` with a street's FOV holes closed by the row's background alone or by the nearer of
  the row's and the column's (``CompletionConfig.centre_holes``), the same way.
* ``sgbm``: ``prop`` under SGBM settings around today's (:func:`sgbm_candidates`), one SGBM run each.
* ``modes``: ``prop``, ``rgbd_ds``, ``full`` and ``auto`` with the shipped networks, and the row-fill
  baseline. The networks were trained on the train split, so the modes that run them are scored only on
  the scenes their manifests do not name as training scenes; the rule candidates for ``auto`` are read
  off the scene features (the street test, the measured scale) without running anything again.
* ``recipe``: a training recipe cross-validated by :mod:`app.training.fold_runs`, each scene answered by
  the fold model that did not train on it (``rgbd_ds``), beside the modes search's scores of the same
  scenes, and ``auto``'s candidates that use it where the shipped networks do not run.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from app.evaluation.cross_validation import (
    SceneScore,
    apply_rule,
    assign_folds,
    fold_summary,
    format_summary_table,
    load_scores,
    nested_selection,
    scene_counts,
)
from app.fusion.classical_stereo import SgbmConfig
from app.fusion.completion import CompletionConfig, SegmentConfig

SEARCHES = ("completion", "holes", "sgbm", "modes", "recipe")


def segment_candidates(base: CompletionConfig = CompletionConfig()) -> dict[str, CompletionConfig]:
    """The segment-plane search of 21 December: off, and the region scale, share and clip around it (the
    candidates differ from ``base`` in their segments only)."""
    out = {"segments off": replace(base, segments=replace(base.segments, enabled=False))}
    for k in (100.0, 300.0):
        for share in (0.02, 0.1):
            for clip in (1.2, 1.5):
                seg = SegmentConfig(enabled=True, k=k, min_fraction=share, clip=clip)
                out[f"segments k={k:g} share={share:g} clip={clip:g}"] = replace(base, segments=seg)
    return out


def street_floor_candidates(base: CompletionConfig = CompletionConfig()) -> dict[str, CompletionConfig]:
    """The second stage, on today's segment planes: the smallest measured scale (wide px) at which a scene
    may be a street to the street sides."""
    street = base.planes.street
    return {f"street floor {floor:g} px": replace(base, planes=replace(base.planes, street=replace(
        street, min_scale_px=floor))) for floor in (0.0, 2.0, 4.0, 6.0, 8.0)}


def hole_candidates(base: CompletionConfig = CompletionConfig()) -> dict[str, CompletionConfig]:
    """The search of 21 December (round 13): a street's FOV holes closed by the row's background alone, or
    by the nearer of the row's and the column's backgrounds."""
    return {f"street holes: {name}": replace(base, centre_holes=holes) for name, holes in (
        ("row background", "background"), ("row or column background", "background_column"))}


def sgbm_candidates(base: SgbmConfig = SgbmConfig()) -> dict[str, SgbmConfig]:
    """SGBM settings around round 6's (today's): the block size and the smoothness penalty P2, which a
    first look at KITTI's FOV alone (tuning.md, round 13) left undecided, then the margins around block 5
    (round 14). Block 5 wins ``prop`` on every kind, but the street networks were trained on block 7's
    matches and lose with block 5's, so the default stays (tuning.md, round 14)."""
    # The names are the records' keys in runs/cv (a rerun resumes): each names its difference from today's.
    block5 = replace(base, block_size=5)
    return {"sgbm: today's (block 7, P2 96)": base,
            "sgbm: block 5": block5,
            "sgbm: P2 64": replace(base, p2_per_px=64),
            "sgbm: block 5, P2 64": replace(block5, p2_per_px=64),
            # round 14, around block 5: a 5-px window with today's absolute penalties (P = p * block**2),
            # a 3-px window, and block 5's other margins
            "sgbm: block 5, P1 16, P2 192": replace(block5, p1_per_px=16, p2_per_px=192),
            "sgbm: block 5, P2 128": replace(block5, p2_per_px=128),
            "sgbm: block 3": replace(base, block_size=3),
            "sgbm: block 5, uniqueness 10": replace(block5, uniqueness_ratio=10),
            "sgbm: block 5, uniqueness 2": replace(block5, uniqueness_ratio=2),
            # the left-right check's tolerance (tele px): a looser check keeps more of the matches beside
            # occlusions, whose holes are a third of KITTI's FOV error
            "sgbm: left-right 1.5": replace(base, lr_max_diff_px=1.5),
            "sgbm: left-right 2": replace(base, lr_max_diff_px=2.0),
            "sgbm: left-right 3": replace(base, lr_max_diff_px=3.0)}


def search_sgbm(root: str | Path, out: str | Path) -> str:
    """Scores ``prop`` under each of :func:`sgbm_candidates` on every real scene; returns the report."""
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry

    candidates = sgbm_candidates()
    pipelines = {n: Pipeline(ModelRegistry.empty(), classical=c) for n, c in candidates.items()}

    def answer(s, todo):
        request = PipelineRequest(s.wide, s.tele, s.rig, "prop", StereoSource.classical)
        return {n: pipelines[n].run(request).disparity for n in todo}, {}

    scores = score_real(root, out, list(candidates), answer)
    return report(scores, {n: n for n in candidates})


def score_real(root: str | Path, out: str | Path, names: list[str],
               answer: Callable[[object, list[str]], tuple[dict[str, np.ndarray], dict[str, float]]],
               kinds: tuple[str, ...] | None = None) -> list[SceneScore]:
    """Scores ``names`` on every real scene: ``answer(sample, todo)`` gives ``({name: (H, W) disparity},
    features)`` for the names ``todo`` that ``out`` does not hold yet for that scene, or None to leave the
    scene out; the scores are appended to ``out`` scene by scene."""
    from app.training.realstereo import REAL_KINDS, iter_realstereo

    out = Path(out)
    done = {(s.scene, s.method) for s in load_scores(out)} if out.exists() else set()
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    with open(out, "a") as f:
        for i, s in enumerate(iter_realstereo(root, "all", kinds or REAL_KINDS)):
            todo = [n for n in names if (s.name, n) not in done]
            if not todo:
                continue
            answered = answer(s, todo)
            if answered is None:  # the scene is not one this search scores (no held-out model answers it)
                continue
            maps, features = answered
            for name in todo:
                score = SceneScore(s.name, s.meta["kind"], s.meta["group"], name,
                                   scene_counts(maps[name], s.disparity, s.rig), features)
                f.write(json.dumps(asdict(score)) + "\n")
            f.flush()
            print(f"{i + 1} scenes, {time.time() - t0:.0f} s: {s.name}", flush=True)
    return [s for s in load_scores(out) if s.method in names]


def search_completion(root: str | Path, out: str | Path,
                      stages: list[dict[str, CompletionConfig]] | None = None) -> str:
    """Scores the segment-plane candidates, then the street floor's on today's segment planes (or the
    candidates of ``stages``); returns one report per stage."""
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry

    stages = stages or [segment_candidates(), street_floor_candidates()]
    candidates = {n: c for stage in stages for n, c in stage.items()}
    pipeline = Pipeline(ModelRegistry.empty())  # prop needs no network

    def answer(s, todo):
        maps = pipeline.prop_variants(PipelineRequest(s.wide, s.tele, s.rig, "prop", StereoSource.classical),
                                      {n: candidates[n] for n in todo})
        return {n: est.disparity for n, est in maps.items()}, {}

    scores = score_real(root, out, list(candidates), answer)
    return "\n".join(report(scores, {n: n for n in stage}) for stage in stages)


def search_modes(root: str | Path, out: str | Path, store: Path) -> str:
    """Scores prop, full, auto and row fill with the shipped networks, and auto's rule candidates, on the
    scenes the networks did not train on; returns the report."""
    from app.evaluation.baselines import sgbm_row_fill
    from app.inference.modes import AUTO_SMALL_SCALE_MODE, AUTO_STREET_MODE, RGBD_SIDENET, StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry

    registry = ModelRegistry.load(store)
    pipeline = Pipeline(registry)
    work_width = registry.get(RGBD_SIDENET).manifest.preprocessing.work_width
    # rgbd_ds: RGBD-SHG-SIDENet alone with the decision selection, the mode a network trained on every kind
    # could answer every kind with (full also fuses SHG-Fusion, trained on streets)
    modes = ["prop", "rgbd_ds", AUTO_STREET_MODE, "auto"] + ([AUTO_SMALL_SCALE_MODE] if pipeline.availability(
        AUTO_SMALL_SCALE_MODE, StereoSource.classical)[0] else [])

    def answer(s, todo):
        results = pipeline.run_modes(PipelineRequest(s.wide, s.tele, s.rig, "prop", StereoSource.classical), modes)
        maps = {m: results[m].disparity for m in modes} | {"rowfill": sgbm_row_fill(s.wide, s.tele, s.rig)}
        return maps, _scene_features(pipeline, s, results["prop"], work_width)

    score_real(root, out, modes + ["rowfill"], answer)
    return modes_report(out, store)


def _scene_features(pipeline, s, prop, work_width: int) -> dict[str, float]:
    """What auto's rules read of a scene: the street test and the measured scale (SGBM's median in the tele
    FOV, in wide and in working pixels)."""
    fov = s.rig.tele_mask() & (prop.confidence > 0) & np.isfinite(prop.disparity) & (prop.disparity > 0)
    scale = float(np.median(prop.disparity[fov])) if fov.any() else float("nan")
    return {"street": float(_is_street(pipeline, s)), "fov_scale_px": scale,
            "work_scale_px": scale * work_width / s.wide.shape[1]}


# rgbd_ds and full answered with the RGBD-SHG-SIDENet of the fold that did not train on the scene (full with
# the shipped SHG-Fusion)
RECIPE_DS, RECIPE_FULL = "recipe_ds", "recipe_full"
RECIPE_SMALL_SCALES = (1.0, 2.0, 4.0, 8.0)  # working px below which a rule candidate answers with the recipe


def _fold_stores(run_dir: Path, store: Path) -> dict[str, Path]:
    """scene -> a store serving the RGBD-SHG-SIDENet of the fold that held the scene out, beside the
    other networks of ``store`` (linked into ``fold<i>/served_store``)."""
    from app.inference.model_store import latest_versions
    from app.inference.modes import RGBD_SIDENET

    held_by: dict[str, Path] = {}
    for split_path in sorted(run_dir.glob("fold*/split.json")):
        fold = split_path.parent
        own = latest_versions(fold / "store")
        if RGBD_SIDENET not in own:
            raise FileNotFoundError(f"{fold} has not exported its {RGBD_SIDENET} yet (its run is unfinished)")
        served = fold / "served_store"
        for name, vdir in (latest_versions(store) | {RGBD_SIDENET: own[RGBD_SIDENET]}).items():
            link = served / name / vdir.name
            if not link.exists():
                link.parent.mkdir(parents=True, exist_ok=True)
                link.symlink_to(vdir.resolve(), target_is_directory=True)
        held_by |= {name: served for name in json.loads(split_path.read_text())["val"]}
    if not held_by:
        raise FileNotFoundError(f"{run_dir} holds no fold run (fold*/split.json)")
    return held_by


def search_recipe(root: str | Path, out: str | Path, run_dir: str | Path, modes_scores: str | Path,
                  store: Path) -> str:
    """Scores a cross-validated training recipe of RGBD-SHG-SIDENet through the pipeline
    (:mod:`app.training.fold_runs`): each scene that a fold held out is answered by ``rgbd_ds`` and ``full``
    with that fold's final weights (no validation chose them) and the shipped SHG-Fusion; then the modes
    search's held-out scores of those scenes (``modes_scores``, from ``--search modes``) and ``auto``'s rule
    candidates, by nested selection."""
    from app.fusion.completion.hole_selector import shipped_selector
    from app.inference.modes import AUTO_STREET_MODE, RGBD_SIDENET, StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry

    held_by = _fold_stores(Path(run_dir), Path(store))
    selector = shipped_selector(store)
    pipelines = {p: Pipeline(ModelRegistry.load(p), hole_selector=selector) for p in sorted(set(held_by.values()))}
    served = Pipeline(ModelRegistry.load(store))
    work_width = served.registry.get(RGBD_SIDENET).manifest.preprocessing.work_width

    def answer(s, todo):
        if s.name not in held_by:
            return None
        results = pipelines[held_by[s.name]].run_modes(
            PipelineRequest(s.wide, s.tele, s.rig, "prop", StereoSource.classical), ["prop", "rgbd_ds", AUTO_STREET_MODE])
        maps = {RECIPE_DS: results["rgbd_ds"].disparity, RECIPE_FULL: results[AUTO_STREET_MODE].disparity}
        return maps, _scene_features(served, s, results["prop"], work_width)

    recipe = score_real(root, out, [RECIPE_DS, RECIPE_FULL], answer)
    return recipe_report(recipe, modes_scores, store)


def auto_rule(floor: float | None, street_answer: str, small: tuple[str, float] | None = None,
              other: str = "prop"):
    """A rule for ``auto`` read off a scene's features (the street test, the scale in working px): a street
    at ``floor`` or above (any street when None) gets ``street_answer``; else, with ``small = (answer,
    px)``, a scene under ``px`` gets that answer; else ``other``."""
    def pick(s: SceneScore) -> str:
        scale = s.features["work_scale_px"]
        if s.features["street"] and (floor is None or scale >= floor):
            return street_answer
        if small is not None and scale < small[1]:
            return small[0]
        return other
    return pick


def recipe_report(recipe: list[SceneScore], modes_scores: str | Path, store: Path) -> str:
    """The recipe's held-out scores beside the modes search's on the same scenes, with auto's candidates:
    a street at the shipped networks' scale floor answered by ``full``, ``recipe_full`` or ``recipe_ds``
    (the anchored ``recipe_ds`` also at any scale), every other scene by ``prop``, by ``recipe_ds``, or by
    ``recipe_ds`` below a scale only."""
    from app.inference.modes import AUTO_STREET_MODE, RGBD_ALLKINDS

    # the recipe's fold models stand for the all-kinds network: its own training scenes stay in (``modes_scores``
    # must then come from a store without it, whose auto did not run it)
    held_out, floor = _held_out(modes_scores, store, ignore=(RGBD_ALLKINDS,))
    scenes = {s.scene for s in recipe} & {s.scene for s in held_out}
    scores = [s for s in held_out + recipe if s.scene in scenes]

    candidates: dict = {"prop": "prop", RECIPE_DS: RECIPE_DS, RECIPE_FULL: RECIPE_FULL}
    streets = [(AUTO_STREET_MODE, True), (RECIPE_FULL, True), (RECIPE_DS, True), (RECIPE_DS, False)]
    for street_answer, gated in streets:
        head = f"street{' at the floor' if gated else ' (any scale)'}: {street_answer}"
        street_floor = floor if gated else None
        candidates[f"{head}, else prop"] = auto_rule(street_floor, street_answer)
        candidates[f"{head}, else {RECIPE_DS}"] = auto_rule(street_floor, street_answer, other=RECIPE_DS)
        for small in RECIPE_SMALL_SCALES:
            candidates[f"{head}; below {small:g} working px: {RECIPE_DS}; else prop"] = \
                auto_rule(street_floor, street_answer, (RECIPE_DS, small))
    return report(scores, candidates, {"auto, as the pipeline answered": "auto"})


def modes_report(scores_path: str | Path, store: Path) -> str:
    """The modes search's report from its per-scene scores (``--out`` of ``--search modes``): the answers
    and ``auto``'s rule candidates on the scenes the store's networks did not train on, with the nested
    selection; what ``python -m app evaluate --cv-scores`` prints into docs/evaluation.md too."""
    from app.inference.modes import AUTO_SMALL_SCALE_MODE, AUTO_SMALL_SCALE_PX, AUTO_STREET_MODE

    held_out, floor = _held_out(scores_path, store)

    candidates: dict = {"prop": "prop", "rowfill": "rowfill", "full": AUTO_STREET_MODE, "rgbd_ds": "rgbd_ds",
                        "street: full (no scale floor)": auto_rule(None, AUTO_STREET_MODE),
                        "street: full, else rgbd_ds": auto_rule(None, AUTO_STREET_MODE, other="rgbd_ds")}
    if floor is not None:
        candidates[f"street at >= {floor:g} working px: full"] = auto_rule(floor, AUTO_STREET_MODE)
    if any(s.method == AUTO_SMALL_SCALE_MODE for s in held_out):
        candidates[AUTO_SMALL_SCALE_MODE] = AUTO_SMALL_SCALE_MODE
        candidates[f"street at the floor: full; below {AUTO_SMALL_SCALE_PX:g} working px: "
                   f"{AUTO_SMALL_SCALE_MODE}; else prop (auto)"] = auto_rule(
            floor, AUTO_STREET_MODE, (AUTO_SMALL_SCALE_MODE, AUTO_SMALL_SCALE_PX))
    # the rule rows read the scene's features, which differ slightly from what the pipeline measures:
    # the pipeline's own auto is shown beside them
    return report(held_out, candidates, {"auto, as the pipeline answered": "auto"})


# what --search modes scores on every scene (anchored_ds where the store holds its network)
MODES_SCORED = ("prop", "rowfill", "rgbd_ds", "anchored_ds", "full", "auto")


def _held_out(scores_path: str | Path, store: Path, ignore: tuple[str, ...] = ()) -> tuple[list[SceneScore], float | None]:
    """The modes search's scores on the scenes that none of the networks auto runs (with SGBM, the default)
    trained on (their manifests' ``training.scenes``), but those of ``ignore``, and the street networks'
    scale floor."""
    from app.inference.model_store import latest_versions, read_manifest
    from app.inference.modes import AUTO_SMALL_SCALE_MODE, AUTO_STREET_MODE, FUSION_MODES, RGBD_SIDENET, StereoSource

    versions = latest_versions(Path(store))
    manifest = read_manifest(versions[RGBD_SIDENET])
    run = {m for mode in (AUTO_STREET_MODE, AUTO_SMALL_SCALE_MODE) for m in FUSION_MODES[mode].models(StereoSource.classical)}
    trained = {scene for name, vdir in versions.items() if name in run and name not in ignore
               for scene in read_manifest(vdir).training.get("scenes", [])}
    held_out = [s for s in load_scores(scores_path) if s.method in MODES_SCORED and s.scene not in trained]
    return held_out, manifest.preprocessing.min_scale_px


def modes_cv_figures(scores_path: str | Path, store: Path) -> dict[str, dict[str, dict[str, float]]]:
    """Per mode of :data:`MODES_SCORED`, the held-out figures per kind (:func:`fold_summary`: pooled D1-all,
    cen, sur, bad-1 and the fold mean ± sd), as the report's rows: what the model cards record."""
    held_out, _ = _held_out(scores_path, store)
    fold_of = assign_folds(held_out)
    present = {s.method for s in held_out}  # a store without the all-kinds network scores no anchored_ds
    return {mode: fold_summary(apply_rule(held_out, mode, mode), fold_of) for mode in MODES_SCORED if mode in present}


def _is_street(pipeline, s) -> bool:
    """Whether the street test passes (what auto reads before its scale floor)."""
    from app.fusion.completion import street_scene
    from app.fusion.classical_stereo import classical_stereo

    centre, conf = classical_stereo(s.wide, s.tele, s.rig, pipeline.classical)
    return street_scene(centre, conf, s.rig, pipeline.surround.planes)


def report(scores: list[SceneScore], candidates: dict, shown: dict | None = None) -> str:
    """The per-candidate table and the nested selection's choice and held-out figures; ``shown``: rows to
    print above them that the selection does not choose among (what the pipeline itself answered)."""
    fold_of = assign_folds(scores)
    rows = {n: fold_summary(apply_rule(scores, rule, n), fold_of) for n, rule in (shown or {}).items()}
    rows |= {n: fold_summary(apply_rule(scores, rule, n), fold_of) for n, rule in candidates.items()}
    picked = nested_selection(scores, candidates, fold_of)
    rows["nested choice (held-out folds)"] = picked["summary"]
    return format_summary_table(rows) + "\n\nchosen per fold: " + ", ".join(picked["chosen"]) + "\n"
