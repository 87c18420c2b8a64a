"""Cross-validation of a training recipe: one config trained once per fold of the real folder, each run
validated on the fold it did not train on, and its step count chosen by nested selection.

A checkpoint chosen on the scenes it is then scored on looks better than it is (issue 22: 31 validation
frames chose the street networks, and on new frames they lost to the classical answer). Here fold ``i``'s run
(:func:`fold_config`) trains on every scene outside fold ``i`` (the folds the scorer deals,
:func:`app.training.realstereo.fold_split`) and exports nothing; its validations, on fold ``i``'s scenes,
are its held-out learning curve (the run's ``val.jsonl``). :func:`fold_report` puts the folds side by side:
per step and kind the held-out D1 with the spread over folds, the classical completion's on the same scenes,
and the step chosen on the other folds for each fold, scored on that fold.

    python -m app train --config configs/train/cv/rgbd_allkinds_cv.yaml --cv-fold 0   # .. 4, resumable
    python -m app train --config configs/train/cv/rgbd_allkinds_cv.yaml --cv-report
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from app.evaluation.cross_validation import DEFAULT_FOLDS
from app.training.config import TrainConfig
from app.training.realstereo import REAL_KINDS, fold_split
from app.training.trainer import VAL_LOG

N_FOLDS = max(DEFAULT_FOLDS.values())
_CLASSICAL = "classical completion"


def _init_training_scenes(cfg: TrainConfig) -> list[str]:
    """The scenes the model a run starts from trained on: they stay in training in every fold."""
    if not cfg.init_from:
        return []
    from app.inference.model_store import read_manifest

    return list(read_manifest(Path(cfg.init_from)).training.get("scenes", []))


def fold_config(cfg: TrainConfig, fold: int) -> TrainConfig:
    """The config of fold ``fold``'s run: its own run folder (``<run_dir>/fold<i>``, with the fold's
    ``split.json`` and a ``store`` for its final step's weights, which no validation chose), and a cache that
    borrows the recipe cache's samples."""
    if not 0 <= fold < N_FOLDS:
        raise ValueError(f"--cv-fold must be in 0..{N_FOLDS - 1}, got {fold}")
    if cfg.data.source != "realstereo":
        raise ValueError("a cross-validated recipe trains on the real stereo folder (data.source: realstereo)")
    run = Path(cfg.run_dir) / f"fold{fold}"
    run.mkdir(parents=True, exist_ok=True)
    split_path = run / "split.json"
    split_path.write_text(json.dumps(fold_split(cfg.data.root, fold, _init_training_scenes(cfg)), indent=1) + "\n")
    data = replace(cfg.data, split_file=str(split_path), cache_dir=f"{cfg.data.cache_dir}_fold{fold}",
                   lend_cache=cfg.data.cache_dir)
    return replace(cfg, run_dir=str(run), store=str(run / "store"), data=data, export="last")


def read_fold_curves(run_dir: str | Path) -> dict[int, dict[int, dict[str, float]]]:
    """fold -> step -> that validation's figures, from each ``fold<i>/val.jsonl`` under ``run_dir``."""
    out: dict[int, dict[int, dict[str, float]]] = {}
    for path in sorted(Path(run_dir).glob(f"fold*/{VAL_LOG}")):
        fold = int(path.parent.name.removeprefix("fold"))
        for line in path.read_text().splitlines():
            row = json.loads(line)
            out.setdefault(fold, {})[int(row.pop("step"))] = row
    return out


def _per_kind(row: dict[str, float], prefix: str) -> dict[str, float]:
    return {k: row[f"{prefix}_{k}"] for k in REAL_KINDS if f"{prefix}_{k}" in row}


def _objective(row: dict[str, float]) -> float:
    return float(np.mean(list(_per_kind(row, "val_d1").values())))


def fold_report(run_dir: str | Path) -> str:
    """The folds' held-out figures (D1-all %, the network's decision as ``rgbd_ds`` answers, and the
    classical completion on the same scenes) per step common to every fold, and the nested choice of step."""
    curves = read_fold_curves(run_dir)
    if not curves:
        raise FileNotFoundError(f"no fold of {run_dir} has validated yet ({VAL_LOG} missing)")
    steps = sorted(set.intersection(*(set(c) for c in curves.values())))
    if not steps:
        raise ValueError(f"the folds of {run_dir} share no validated step yet")
    folds = sorted(curves)

    def cell(values: list[float]) -> str:
        v = 100 * np.asarray(values)
        return f"{v.mean():.1f} ± {v.std(ddof=1) if len(v) > 1 else 0.0:.1f}"

    def row(label: str, per_fold: list[dict[str, float]]) -> str:
        cells = [cell([p[k] for p in per_fold if k in p]) if any(k in p for p in per_fold) else "-"
                 for k in REAL_KINDS]
        return f"| {label} | " + " | ".join(cells) + f" | {cell([np.mean(list(p.values())) for p in per_fold])} |"

    lines = [f"Held-out D1-all % per kind, mean ± sd over folds {folds} (each fold's run validated on the "
             "scenes it did not train on):", "",
             "| answer | " + " | ".join(REAL_KINDS) + " | mean over kinds |",
             "|---|" + "---|" * (len(REAL_KINDS) + 1)]
    lines.append(row(_CLASSICAL, [_per_kind(curves[f][steps[0]], "val_d1_completion") for f in folds]))
    for step in steps:
        lines.append(row(f"network at step {step}", [_per_kind(curves[f][step], "val_d1") for f in folds]))
    chosen, held_out = [], []
    for f in folds:  # the step the other folds score best, scored on fold f
        others = [g for g in folds if g != f] or [f]
        best = min(steps, key=lambda s: np.mean([_objective(curves[g][s]) for g in others]))
        chosen.append(best)
        held_out.append(_per_kind(curves[f][best], "val_d1"))
    lines.append(row("nested choice of step (held-out folds)", held_out))
    lines += ["", "chosen per fold: " + ", ".join(f"fold {f}: step {s}" for f, s in zip(folds, chosen))]
    return "\n".join(lines) + "\n"
