"""evaluate and real-check: the modes measured against ground truth, and pictured on real photographs."""

from __future__ import annotations

import argparse
from pathlib import Path

from app.cli.options import DEFAULT_STORE, _add_backend_args, _hw


def cmd_evaluate(args) -> int:
    from app.evaluation.runner import evaluate_cli

    return evaluate_cli(args)


def cmd_real_check(args) -> int:
    from app.evaluation.real_check import write_check
    from app.inference.pipeline import Pipeline
    from app.inference.registry import ModelRegistry

    out = args.out or Path("docs/images") / f"real_check_{args.split}.jpg"
    keys = write_check(Pipeline(ModelRegistry.load(args.store, backend=args.backend, onnx_cache=args.onnx_cache)),
                       out, args.split)
    print(f"wrote {out}: {', '.join(keys)}")
    return 0


def add_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="D1 and EPE of fusion modes and baselines, as the paper reports them")
    p.add_argument("--dataset", action="append", default=None,
                   help="synth-test, synth-val (for model selection), motorcycle, realstereo:DIR (the real "
                        "stereo folder, with --split), kitti:DIR, sceneflow:DIR or middlebury:DIR (repeatable)")
    p.add_argument("--split", default="val", choices=("train", "val", "all"),
                   help="realstereo:DIR: which fixed split (configs/splits/realstereo.json); select on val")
    p.add_argument("--per-scene", action="store_true", help="realstereo: also one row per scene (dataset:scene)")
    p.add_argument("--modes", default="all", help="comma-separated fusion modes, or 'all'")
    p.add_argument("--stereo", default="learned,classical")
    p.add_argument("--n", type=int, default=24, help="synthetic test samples")
    p.add_argument("--hw", type=_hw, default=None, help="synthetic sample size; default per family")
    p.add_argument("--store", type=Path, default=DEFAULT_STORE)
    p.add_argument("--json", type=Path, default=None, help="also write the table as JSON here")
    p.add_argument("--markdown", type=Path, default=None,
                   help="also write the tables, one per dataset as the paper lays them out, as markdown here")
    p.add_argument("--cv-scores", type=Path, default=None,
                   help="--markdown: also the cross-validated figures per kind, from the per-scene scores of "
                        "`python -m app tune cv --search modes --out FILE` (docs/cross_validation.md)")
    p.add_argument("--write-cards", action="store_true",
                   help="record the measured rows in the model cards of model_store/ (manifest metrics)")
    _add_backend_args(p)
    p.set_defaults(func=cmd_evaluate)


def add_real_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("real-check", help="disparity pictures of every mode on real photographs (no ground truth)")
    p.add_argument("--split", default="dev", choices=["dev", "held-out"])
    p.add_argument("--out", type=Path, default=None, help="default docs/images/real_check_<split>.jpg")
    p.add_argument("--store", type=Path, default=DEFAULT_STORE)
    _add_backend_args(p)
    p.set_defaults(func=cmd_real_check)
