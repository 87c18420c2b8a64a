"""Fitting the hole selector (:mod:`app.fusion.completion.hole_selector`), cross-validated over KITTI's scene
groups, and writing the shipped one.

    python -m app tune cv --root ../shared/realstereo --search hole-selector   # ~2 min on 2 cores

Every KITTI scene that passes the street test (the selector runs in streets only) gives its FOV holes'
candidates and which of them are right against the ground truth. Then:

* 5-fold cross-validation over scene groups (:func:`~app.evaluation.cross_validation.assign_folds`, the
  folds of the other searches): weights fitted on four folds close the fifth's holes, and the fold's FOV
  D1 is reported before (round 13's fixed closing, ``background_column``) and after;
* the 31 validation frames (the ones the networks did not train on, where ``auto`` is scored), closed by
  weights fitted on the train split only;
* the shipped selector: those train-split weights, written with a manifest to
  ``model_store/classical/hole-selector/<version>`` (``--out`` names another model store).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from app.evaluation.cross_validation import assign_folds
from app.evaluation.metrics import labelled_mask, pixel_errors
from app.fusion.completion import CompletionConfig
from app.fusion.completion import hole_selector as hs

VERSION = "0.1.0"


@dataclass
class _Scene:
    name: str
    group: str
    split: str
    fov_n: int  # labelled FOV pixels
    fov_wrong: int  # wrong by D1 under the fixed closing
    features: np.ndarray
    available: np.ndarray
    right: np.ndarray
    labelled: np.ndarray  # (n,) the holes with ground truth
    fixed_wrong: np.ndarray  # (n,) the fixed closing wrong there


def _scenes(root: str | Path) -> list[_Scene]:
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest, _Run
    from app.inference.registry import ModelRegistry
    from app.training.realstereo import iter_realstereo, split_scenes

    # the fixed closing the selector replaces, whatever today's default
    pipeline = Pipeline(ModelRegistry.empty(), surround=replace(CompletionConfig(), centre_holes="background_column"))
    train = {scene.name for scene in split_scenes(root, "train", ("kitti",))}
    out, t0 = [], time.time()
    for s in iter_realstereo(root, "all", ("kitti",)):
        run = _Run(pipeline, PipelineRequest(s.wide, s.tele, s.rig, "prop", StereoSource.classical))
        if run.street_parts[1] is None:  # no street: the selector does not run there
            continue
        x0, y0, x1, y1 = s.rig.tele_rect
        fixed = run.decision_centre.disparity[y0:y1, x0:x1]
        gt = s.disparity[y0:y1, x0:x1]
        lab = labelled_mask(gt)
        wrong = pixel_errors(fixed, gt)[1]
        cands = hs.candidates(s.wide, run.centre.disparity, run.centre.confidence, s.rig)
        out.append(_Scene(s.name, s.meta["group"], "train" if s.name in train else "val", int(lab.sum()),
                          int(wrong[lab].sum()), cands.features, cands.available,
                          hs.right_choices(cands, gt), lab[cands.holes], wrong[cands.holes]))
        print(f"{len(out)} street scenes, {time.time() - t0:.0f} s: {s.name}", flush=True)
    return out


def _fit(scenes: list[_Scene]) -> np.ndarray:
    cat = lambda key: np.concatenate([getattr(s, key)[s.labelled] for s in scenes])  # noqa: E731
    return hs.fit_weights(cat("features"), cat("available"), cat("right"))


def _fov_wrong(scene: _Scene, selector: hs.HoleSelector) -> int:
    """The scene's wrong FOV pixels with its holes closed by ``selector`` instead of the fixed closing."""
    pick = selector.pick(scene.features, scene.available)
    chosen_right = np.where(pick >= 0, scene.right[np.arange(len(pick)), np.maximum(pick, 0)], ~scene.fixed_wrong)
    lab = scene.labelled
    return scene.fov_wrong - int(scene.fixed_wrong[lab].sum()) + int((~chosen_right)[lab].sum())


def _pct(scenes: list[_Scene], wrong) -> float:
    return 100.0 * sum(wrong(s) for s in scenes) / max(sum(s.fov_n for s in scenes), 1)


def fit_and_report(root: str | Path, store: Path | None = None) -> str:
    """Cross-validates, fits on the train split, writes the shipped selector; returns the report."""
    scenes = _scenes(root)
    fold_of = assign_folds([SimpleNamespace(kind="kitti", group=s.group) for s in scenes])
    lines = ["| fold | scenes | FOV D1, fixed closing | FOV D1, hole selector (fitted on the other folds) |",
             "|---|---|---|---|"]
    before, after = [], []
    for fold in sorted(set(fold_of.values())):
        held = [s for s in scenes if fold_of[f"kitti/{s.group}"] == fold]
        selector = hs.HoleSelector(_fit([s for s in scenes if s not in held]))
        before.append(_pct(held, lambda s: s.fov_wrong))
        after.append(_pct(held, lambda s: _fov_wrong(s, selector)))
        lines.append(f"| {fold} | {len(held)} | {before[-1]:.2f} | {after[-1]:.2f} |")
    lines.append(f"| mean ± sd | {len(scenes)} | {np.mean(before):.2f} ± {np.std(before):.2f} | "
                 f"{np.mean(after):.2f} ± {np.std(after):.2f} |")
    train = [s for s in scenes if s.split == "train"]
    val = [s for s in scenes if s.split == "val"]
    weights = _fit(train)
    shipped = hs.HoleSelector(weights)
    val_before, val_after = _pct(val, lambda s: s.fov_wrong), _pct(val, lambda s: _fov_wrong(s, shipped))
    lines += ["", f"validation frames ({len(val)}), fitted on the train split ({len(train)}): FOV D1 "
                  f"{val_before:.2f} -> {val_after:.2f} %"]
    holes = sum(int(s.labelled.sum()) for s in train)
    manifest = {
        "name": "hole-selector", "version": VERSION, "architecture": "conditional logit over a hole's four "
        "nearest matches (app/fusion/completion/hole_selector.py)",
        "training": {"data": f"realstereo train split, KITTI street scenes: {len(train)} frames, {holes} "
                             "labelled FOV holes", "scenes": sorted(s.name for s in train),
                     "steps": "L-BFGS, up to 500 iterations (float64), L2 1e-3",
                     "command": "python -m app tune cv --root ../shared/realstereo --search hole-selector"},
        "metrics": {"cv_fov_d1_fixed_closing": [round(x, 3) for x in before],
                    "cv_fov_d1_hole_selector": [round(x, 3) for x in after],
                    "val_fov_d1_fixed_closing": round(val_before, 3),
                    "val_fov_d1_hole_selector": round(val_after, 3)},
        "data_terms": "KITTI: CC BY-NC-SA 3.0, non-commercial (the weights were fitted on KITTI frames)",
    }
    folder = (store or hs.REPO_STORE) / hs.SELECTOR_DIR / VERSION
    path = hs.save_selector(folder, weights, manifest)
    lines.append(f"wrote {path}; weights: " + ", ".join(f"{n} {w:+.2f}" for n, w in zip(hs.FEATURES, weights)))
    return "\n".join(lines) + "\n"
