"""k-fold cross-validation over physical scene groups of the real stereo folder, scored per kind.

One validation split of 31 KITTI frames and 4 rooms chose settings that did not hold on new photographs, so
every choice (a mode, a rule of ``auto``, a checkpoint) is scored here instead:

* every real scene (KITTI streets, Middlebury rooms, ETH3D) is scored once per candidate method, and its
  per-region counts (labelled pixels, D1 outliers, bad-1 pixels) are kept (:func:`score_scenes`), so a rule
  that picks a method per scene is scored from the counts without running anything again;
* the scenes are dealt into folds by physical scene (:attr:`RealScene.group`: sizes, variants, families and
  the camera pairs of one ETH3D place stay together), per kind, so each fold holds every kind
  (:func:`assign_folds`);
* a method's figure of a kind is the pooled D1 of each fold, summarised by the mean and the spread over the
  folds (:func:`fold_summary`); a choice among candidates is made on the other folds and scored on the held-out
  one (:func:`nested_selection`), so the figure of the choice is not the figure it was chosen on.

The objective is the mean over kinds of their D1-all: a change that wins on one kind and loses on another
must win on the mean, and the per-kind figures say where it lost.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from app.evaluation.metrics import labelled_mask, pixel_errors, region_masks
from app.geometry import TeleWideRig

# Folds per kind: ETH3D has 4 places (one fold each), KITTI 154 frames, the rooms 25 scene groups.
DEFAULT_FOLDS = {"kitti": 5, "middlebury": 5, "eth3d": 4}
COUNTS = ("n", "d1", "bad1")


@dataclass
class SceneScore:
    """One scene's counts for one method: ``counts[region][n|d1|bad1]`` labelled pixels, D1 outliers and
    pixels off by more than 1 px (ETH3D's bad-1), over all, the tele FOV (cen) and the rest (sur)."""

    scene: str
    kind: str
    group: str
    method: str
    counts: dict[str, dict[str, int]]
    features: dict[str, float] = field(default_factory=dict)


def scene_counts(pred: np.ndarray, gt: np.ndarray, rig: TeleWideRig) -> dict[str, dict[str, int]]:
    """The per-region counts of one map (D1 as :mod:`app.evaluation.metrics` defines it; a missing
    estimate is wrong for both D1 and bad-1)."""
    lab = labelled_mask(gt)
    err, wrong = pixel_errors(pred, gt)
    bad1 = ~np.isfinite(np.asarray(pred, np.float64)) | (err > 1.0)
    out = {}
    for region, mask in region_masks(rig).items():
        m = lab & mask
        out[region] = {"n": int(m.sum()), "d1": int(wrong[m].sum()), "bad1": int(bad1[m].sum())}
    return out


def score_scenes(samples: Iterable, methods: Callable[[object], Mapping[str, np.ndarray]],
                 features: Callable[[object], Mapping[str, float]] | None = None) -> list[SceneScore]:
    """Counts of every method on every sample. ``methods(sample)`` returns ``{method: (H, W) disparity}``
    (one call per sample, so methods that share stages compute them once); ``features(sample)`` the
    scene's facts a rule may read (the street test, the measured scale)."""
    scores = []
    for s in samples:
        feats = dict(features(s)) if features else {}
        for method, pred in methods(s).items():
            scores.append(SceneScore(s.name, s.meta["kind"], s.meta["group"], method,
                                     scene_counts(pred, s.disparity, s.rig), feats))
    return scores


def save_scores(scores: list[SceneScore], path: str | Path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(json.dumps(asdict(s)) for s in scores) + "\n")


def load_scores(path: str | Path) -> list[SceneScore]:
    return [SceneScore(**json.loads(line)) for line in Path(path).read_text().splitlines() if line.strip()]


def assign_folds(scores: Iterable[SceneScore], folds: Mapping[str, int] = DEFAULT_FOLDS,
                 seed: int = 0) -> dict[str, int]:
    """``group -> fold`` per kind: each kind's groups in a seeded order, dealt round-robin into that kind's
    number of folds (its groups, at most). The fold of a kind's group is its index among that kind's folds,
    so fold i of every kind is held out together."""
    groups: dict[str, list[str]] = {}
    for s in scores:
        groups.setdefault(s.kind, [])
        if s.group not in groups[s.kind]:
            groups[s.kind].append(s.group)
    out = {}
    for kind, names in groups.items():
        k = min(folds.get(kind, 5), len(names))
        order = np.random.default_rng(seed).permutation(sorted(names))
        for i, g in enumerate(order):
            out[f"{kind}/{g}"] = i % k
    return out


def _pooled(scores: Iterable[SceneScore], region: str = "all", metric: str = "d1") -> float:
    n = wrong = 0
    for s in scores:
        n += s.counts[region]["n"]
        wrong += s.counts[region][metric]
    return 100.0 * wrong / n if n else float("nan")


def _by(scores: Iterable[SceneScore]) -> dict[tuple[str, str], dict[str, SceneScore]]:
    """``(kind, scene) -> {method: score}``."""
    out: dict[tuple[str, str], dict[str, SceneScore]] = {}
    for s in scores:
        out.setdefault((s.kind, s.scene), {})[s.method] = s
    return out


Rule = Callable[[SceneScore], str]
"""A rule picks the method that answers a scene, from the scene's features (the first score's)."""


def apply_rule(scores: list[SceneScore], rule: Rule | str, label: str | None = None) -> list[SceneScore]:
    """The scores of a rule: each scene scored by the method the rule picks for it (a method's name is the
    rule that always picks it)."""
    pick = (lambda s, m=rule: m) if isinstance(rule, str) else rule
    out = []
    for (_, _), by_method in _by(scores).items():
        first = next(iter(by_method.values()))
        chosen = by_method[pick(first)]
        out.append(SceneScore(chosen.scene, chosen.kind, chosen.group, label or str(rule), chosen.counts,
                              chosen.features))
    return out


def fold_summary(scores: list[SceneScore], fold_of: Mapping[str, int]) -> dict[str, dict[str, float]]:
    """Per kind: the pooled figures of every scene (``d1_all``, ``d1_cen``, ``d1_sur``, ``bad1_all``) and
    the mean and standard deviation of the per-fold pooled D1-all (``fold_mean``, ``fold_std``,
    ``folds``); under ``"mean"``, the mean over kinds of ``d1_all`` and of ``fold_mean``."""
    out: dict[str, dict[str, float]] = {}
    kinds = sorted({s.kind for s in scores})
    for kind in kinds:
        mine = [s for s in scores if s.kind == kind]
        per_fold = {}
        for s in mine:
            per_fold.setdefault(fold_of[f"{kind}/{s.group}"], []).append(s)
        d1 = [_pooled(v) for _, v in sorted(per_fold.items())]
        out[kind] = {"d1_all": _pooled(mine), "d1_cen": _pooled(mine, "cen"), "d1_sur": _pooled(mine, "sur"),
                     "bad1_all": _pooled(mine, "all", "bad1"), "fold_mean": float(np.mean(d1)),
                     "fold_std": float(np.std(d1)), "folds": len(d1), "scenes": len(mine)}
    out["mean"] = {"d1_all": float(np.mean([out[k]["d1_all"] for k in kinds])),
                   "fold_mean": float(np.mean([out[k]["fold_mean"] for k in kinds]))}
    return out


def objective(scores: list[SceneScore]) -> float:
    """The mean over kinds of the pooled D1-all: what a choice minimises."""
    kinds = sorted({s.kind for s in scores})
    return float(np.mean([_pooled([s for s in scores if s.kind == k]) for k in kinds]))


def nested_selection(scores: list[SceneScore], candidates: Mapping[str, Rule | str],
                     fold_of: Mapping[str, int]) -> dict:
    """Chooses among ``candidates`` by cross-validation: for each fold, the candidate with the lowest
    :func:`objective` on the other folds answers the held-out fold. Returns the choice per fold and the
    :func:`fold_summary` of the held-out answers (what choosing this way reaches on scenes it did not see)."""
    ruled = {name: apply_rule(scores, rule, name) for name, rule in candidates.items()}
    n_folds = max(fold_of.values()) + 1
    chosen, held_out = [], []
    for f in range(n_folds):
        def fold(s: SceneScore) -> int:
            return fold_of[f"{s.kind}/{s.group}"]
        best = min(ruled, key=lambda name: objective([s for s in ruled[name] if fold(s) != f]))
        chosen.append(best)
        held_out += [s for s in ruled[best] if fold(s) == f]
    return {"chosen": chosen, "summary": fold_summary(held_out, fold_of)}


def format_summary_table(rows: Mapping[str, Mapping[str, Mapping[str, float]]],
                         kinds: tuple[str, ...] = ("kitti", "middlebury", "eth3d")) -> str:
    """A markdown table: one row per method, per kind ``D1-all (cen / sur) ±fold spread``, then ETH3D's
    bad-1 and the mean over kinds."""
    head = "| method | " + " | ".join(f"{k} D1-all (cen / sur), mean ± sd over folds" for k in kinds)
    lines = [head + " | eth3d bad-1 | mean over kinds |", "|---" * (len(kinds) + 3) + "|"]
    for name, summary in rows.items():
        cells = []
        for k in kinds:
            r = summary.get(k)
            cells.append("" if r is None else f"{r['d1_all']:.1f} ({r['d1_cen']:.1f} / {r['d1_sur']:.1f}), "
                                              f"{r['fold_mean']:.1f} ± {r['fold_std']:.1f}")
        bad1 = summary.get("eth3d", {}).get("bad1_all", float("nan"))
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {bad1:.1f} | {summary['mean']['d1_all']:.1f} |")
    return "\n".join(lines)


__all__ = ["DEFAULT_FOLDS", "SceneScore", "apply_rule", "assign_folds", "fold_summary",
           "format_summary_table", "load_scores", "nested_selection", "objective", "save_scores",
           "scene_counts", "score_scenes"]

