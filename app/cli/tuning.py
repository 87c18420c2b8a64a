"""tune: the search for the classical pipeline's defaults, on synthetic or real data (docs/tuning.md)."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_tune(args) -> int:
    if args.what == "cv":
        from app.fusion import tune_cv

        if args.root is None:
            raise SystemExit("error: tune cv needs --root, the real stereo folder (e.g. ../shared/realstereo)")
        out = args.out or Path("runs/cv") / f"{args.search}.jsonl"
        if args.search == "completion":
            print(tune_cv.search_completion(args.root, out))
        elif args.search == "holes":
            print(tune_cv.search_completion(args.root, out, [tune_cv.hole_candidates()]))
        elif args.search == "sgbm":
            print(tune_cv.search_sgbm(args.root, out))
        elif args.search == "hole-selector":
            from app.fusion.fit_hole_selector import fit_and_report

            print(fit_and_report(args.root, args.out))
        elif args.search == "recipe":
            if args.run_dir is None or args.modes_scores is None:
                raise SystemExit("error: tune cv --search recipe needs --run-dir (the recipe's fold runs) and "
                                 "--modes-scores (the scores of --search modes)")
            print(tune_cv.search_recipe(args.root, out, args.run_dir, args.modes_scores, args.store))
        else:
            print(tune_cv.search_modes(args.root, out, args.store))
        return 0
    if args.what == "real":
        from app.fusion import tune_real

        if args.root is None:
            raise SystemExit("error: tune real needs --root, the real stereo folder (e.g. ../shared/realstereo)")
        workers = tune_real.default_workers()
        if args.measure:
            tune_real.measure_real(args.root, args.split, workers)
        elif args.street:
            tune_real.tune_street(args.root, workers)
        else:
            tune_real.tune_real(args.root, workers)
        return 0
    from app.fusion import tune

    (tune.tune if args.what == "tune" else tune.measure)(args.n)
    return 0


def add_tune(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tune", help="choose the classical SGBM/completion defaults on synthetic val data, or "
                                    "measure them on the test split and Motorcycle (docs/tuning.md)")
    p.add_argument("what", choices=("tune", "measure", "real", "cv"))
    p.add_argument("--n", type=int, default=24, help="number of synthetic seeds")
    p.add_argument("--root", type=Path, default=None, help="real: the real stereo folder")
    p.add_argument("--measure", action="store_true", help="real: measure the defaults on a split")
    p.add_argument("--split", choices=("train", "val"), default="val", help="real --measure: which split")
    p.add_argument("--street", action="store_true",
                   help="real: rounds 8-9 only, the street sides and the holes' fill from today's defaults")
    p.add_argument("--search", choices=("completion", "holes", "sgbm", "modes", "recipe", "hole-selector"),
                   default="completion",
                   help="cv: score the completion's candidates, the closing of a street's FOV holes or "
                        "SGBM's settings (no network), the modes and auto's rule, or a cross-validated training "
                        "recipe's fold models; or fit the hole selector (cross-validated) and write the shipped one")
    p.add_argument("--out", type=Path, default=None,
                   help="cv: the per-scene scores (JSON lines; a rerun resumes), default runs/cv/SEARCH.jsonl; "
                        "for hole-selector the model store it writes into (default model_store)")
    p.add_argument("--store", type=Path, default=Path("model_store"), help="cv --search modes: the model store")
    p.add_argument("--run-dir", type=Path, default=None,
                   help="cv --search recipe: the recipe's run folder (fold*/ of python -m app train --cv-fold)")
    p.add_argument("--modes-scores", type=Path, default=None,
                   help="cv --search recipe: the --out of --search modes, the shipped answers to compare with")
    p.set_defaults(func=cmd_tune)
