"""train, promote and prepare: training a network, its prepared samples, and a trained version into the store."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_train(args) -> int:
    from app.training.config import load_train_config
    from app.training.trainer import train

    cfg = load_train_config(args.config)
    if args.cv_report:
        from app.training.fold_runs import fold_report

        print(fold_report(cfg.run_dir))
        return 0
    if args.cv_fold is not None:
        from app.training.fold_runs import fold_config

        cfg = fold_config(cfg, args.cv_fold)
    train(cfg, resume=args.resume, max_minutes=args.max_minutes, config_path=str(args.config))
    return 0


def cmd_prepare(args) -> int:
    from app.training.config import load_train_config
    from app.training.prepared import prepare_data

    prepare_data(load_train_config(args.config), workers=args.workers)
    return 0


def cmd_promote(args) -> int:
    from app.inference.model_store import promote

    target = promote(args.source, args.store, args.version, args.how, args.notes or "")
    print(f"promoted {args.source} to {target}")
    return 0


def add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a network from a YAML config")
    p.add_argument("--config", required=True, type=Path)
    p.add_argument("--resume", action="store_true", help="continue exactly from the run folder's last checkpoint")
    p.add_argument("--max-minutes", type=float, default=None, help="stop cleanly (with a checkpoint) after this long")
    p.add_argument("--cv-fold", type=int, default=None, metavar="I",
                   help="train the recipe on every real scene outside cross-validation fold I, validated on fold I, "
                        "exporting nothing (app.training.fold_runs)")
    p.add_argument("--cv-report", action="store_true",
                   help="print the recipe's held-out figures over its folds and the nested choice of step")
    p.set_defaults(func=cmd_train)


def add_promote(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("promote", help="copy a trained model version (e.g. an ablation arm's) into the model store")
    p.add_argument("source", type=Path, help="a version folder, e.g. runs/ablation/ARM/store/NAME/0.0.1")
    p.add_argument("--version", required=True, help="the version it gets in the store")
    p.add_argument("--store", type=Path, default=Path("model_store"))
    p.add_argument("--how", required=True, help="why this one: recorded in training.promoted_from")
    p.add_argument("--notes", default=None, help="replaces the manifest's notes (shortfalls, selection)")
    p.set_defaults(func=cmd_promote)


def add_prepare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("prepare", help="write the prepared training samples a train config reads (resumable)")
    p.add_argument("--config", required=True, type=Path)
    p.add_argument("--workers", type=int, default=2, help="processes rendering samples in parallel")
    p.set_defaults(func=cmd_prepare)
