"""Completion settings chosen by cross-validation over scene groups, scored per kind.

    python -m app tune cv --root ../shared/realstereo --out runs/cv/completion.jsonl

Each candidate is a named :class:`CompletionConfig`; every real scene (KITTI streets, Middlebury rooms,
ETH3D) is answered by ``prop`` under every candidate from one SGBM run (:meth:`Pipeline.prop_variants`),
and the per-scene counts go to a JSON-lines file as they come, so an interrupted search resumes where it
stopped. The report is :mod:`app.evaluation.cross_validation`'s: each candidate's D1 per kind with the
spread over folds, and the candidate a nested selection picks per fold with what that choice reaches on
the folds it did not see.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

from app.evaluation.cross_validation import (
    SceneScore,
    assign_folds,
    fold_summary,
    format_summary_table,
    load_scores,
    nested_selection,
    scene_counts,
)
from app.fusion.completion import CompletionConfig, SegmentConfig


def segment_candidates(base: CompletionConfig = CompletionConfig()) -> dict[str, CompletionConfig]:
    """The segment-plane search of 21 December: off, and the region scale, share and clip around it."""
    off = replace(base, segments=replace(base.segments, enabled=False))
    out = {"segments off": off}
    for k in (100.0, 300.0):
        for share in (0.02, 0.1):
            for clip in (1.2, 1.5):
                seg = SegmentConfig(enabled=True, k=k, min_fraction=share, clip=clip)
                out[f"segments k={k:g} share={share:g} clip={clip:g}"] = replace(base, segments=seg)
    return out


def score_candidates(root: str | Path, candidates: dict[str, CompletionConfig], out: str | Path,
                     kinds: tuple[str, ...] | None = None) -> list[SceneScore]:
    """Scores every candidate on every real scene, appending to ``out`` and skipping what it holds."""
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry
    from app.training.realstereo import REAL_KINDS, iter_realstereo

    out = Path(out)
    done = {(s.scene, s.method) for s in load_scores(out)} if out.exists() else set()
    out.parent.mkdir(parents=True, exist_ok=True)
    pipeline = Pipeline(ModelRegistry.empty())  # prop needs no network
    t0 = time.time()
    with open(out, "a") as f:
        for i, s in enumerate(iter_realstereo(root, "all", kinds or REAL_KINDS)):
            todo = {n: c for n, c in candidates.items() if (s.name, n) not in done}
            if not todo:
                continue
            maps = pipeline.prop_variants(PipelineRequest(s.wide, s.tele, s.rig, "prop", StereoSource.classical), todo)
            for name, est in maps.items():
                score = SceneScore(s.name, s.meta["kind"], s.meta["group"], name,
                                   scene_counts(est.disparity, s.disparity, s.rig))
                f.write(json.dumps(score.__dict__) + "\n")
            f.flush()
            print(f"{i + 1} scenes, {time.time() - t0:.0f} s: {s.name}", flush=True)
    return load_scores(out)


def report(scores: list[SceneScore], candidates: list[str]) -> str:
    """The per-candidate table and the nested selection's choice and held-out figures."""
    fold_of = assign_folds(scores)
    rows = {n: fold_summary([s for s in scores if s.method == n], fold_of) for n in candidates}
    picked = nested_selection(scores, {n: n for n in candidates}, fold_of)
    rows["nested choice (held-out folds)"] = picked["summary"]
    return (format_summary_table(rows) + "\n\nchosen per fold: " + ", ".join(picked["chosen"]) + "\n")
