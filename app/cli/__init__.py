"""The command line: the only place that parses arguments.

    python -m app predict  --wide W.png --tele T.png --out OUT [--mode full] [--stereo learned|classical] [--rig auto] ...
    python -m app bokeh    --wide W.png (--tele T.png | --disparity D.npy|D.png) --focus X,Y --out OUT.jpg
    python -m app serve    [--host 127.0.0.1] [--port 8000] [--engine local|ray] [--serve-config YAML]
    python -m app synth    --split train --n 2000 --hw 192x640 --out data/synth
    python -m app train    --config configs/train/rgbd_lite.yaml [--resume]
    python -m app evaluate [--dataset synth-test|synth-val|motorcycle|realstereo:DIR|kitti:DIR|...] [--split val]
    python -m app real-check [--split dev|held-out]  disparity pictures on real photos (no GT)
    python -m app openapi [--check]                  write (or check) openapi.yaml from the app
    python -m app synth-preview OUT.png [--hw 192x640] [--seeds 0,1]
    python -m app synth-bench [--hw 192x640] [--n 10]
    python -m app bench-nets [--runs 5]
    python -m app export onnx [--model NAME] [--out DIR]  ONNX graphs + manifests (docs/onnx.md)
    python -m app tune tune|measure [--n 24]         the classical defaults (docs/tuning.md)
    python -m app tune real --root DIR [--measure [--split train|val] | --street]   the classical defaults, real data
    python -m app tune cv --root DIR [--search completion|modes] [--out F.jsonl]   cross-validated choices per kind

One module a command group, each with its commands' ``add_<command>`` (the parser) and ``cmd_<command>``
(the work, importing what it needs when it runs): ``pair`` (predict, bokeh), ``serve``, ``synth`` (synth,
synth-preview, synth-bench), ``training`` (train, promote, prepare), ``evaluation`` (evaluate,
real-check), ``tuning`` (tune), ``generated`` (openapi, demo-examples), ``nets`` (export, bench-nets);
``options`` holds what several share. Nothing below imports this package: a tool is reached through
``python -m app <command>``.
"""

from __future__ import annotations

import argparse
import sys

from app.cli import evaluation, generated, nets, pair, serve, synth, training, tuning
from app.cli.options import DEFAULT_STORE

# In the order `python -m app --help` lists them.
COMMANDS = (pair.add_predict, pair.add_bokeh, serve.add_serve, synth.add_synth, training.add_train,
            training.add_promote, training.add_prepare, evaluation.add_evaluate, evaluation.add_real_check,
            generated.add_openapi, synth.add_synth_preview, synth.add_synth_bench, tuning.add_tune,
            generated.add_demo_examples, nets.add_export, nets.add_bench_nets)

__all__ = ["COMMANDS", "DEFAULT_STORE", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m app", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    args.argv = list(argv)  # so a command can record how it was run (evaluate --write-cards)
    if getattr(args, "needs_tele", False) and not args.tele:
        raise SystemExit("error: --tele is required")
    if args.command == "bokeh" and not (args.tele or args.disparity):
        raise SystemExit("error: give --tele (to compute the disparity) or --disparity (to reuse one)")
    if args.command == "bokeh":
        from app.render import DEFAULT_MAX_RADIUS, DEFAULT_STRENGTH

        args.strength = DEFAULT_STRENGTH if args.strength is None else args.strength
        args.max_radius = DEFAULT_MAX_RADIUS if args.max_radius is None else args.max_radius
    return args.func(args)
