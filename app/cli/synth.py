"""synth, synth-preview and synth-bench: the synthetic tele-wide scenes, cached, shown and timed."""

from __future__ import annotations

import argparse
from pathlib import Path

from app.cli.options import _hw

FAMILIES = "street,indoor,layers"


def cmd_synth(args) -> int:
    from app.synth.cache import write_cache

    write_cache(Path(args.out), args.split, args.n, tuple(args.families.split(",")), args.hw, args.zoom)
    return 0


def cmd_synth_preview(args) -> int:
    from app.synth.preview import write_preview

    write_preview(args.out, args.hw, [int(s) for s in args.seeds.split(",")], args.families.split(","))
    return 0


def cmd_synth_bench(args) -> int:
    from app.synth.bench import report

    report(tuple(args.families.split(",")), args.hw, args.n)
    return 0


def add_synth(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="cache synthetic tele-wide samples to disk")
    p.add_argument("--split", default="train", choices=["train", "val", "test"])
    p.add_argument("--n", type=int, required=True)
    p.add_argument("--hw", type=_hw, default=(192, 640))
    p.add_argument("--zoom", type=float, default=2.0)
    p.add_argument("--families", default="street,indoor,layers")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=cmd_synth)


def add_synth_preview(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth-preview", help="contact sheet of synthetic samples (wide, tele, disparity, occlusion)")
    p.add_argument("out")
    p.add_argument("--hw", type=_hw, default=None, help="HxW; the family default when omitted")
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--families", default=FAMILIES)
    p.set_defaults(func=cmd_synth_preview)


def add_synth_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth-bench", help="time synthetic sample generation per family")
    p.add_argument("--hw", type=_hw, default=None)
    p.add_argument("--n", type=int, default=10)
    p.add_argument("--families", default=FAMILIES)
    p.set_defaults(func=cmd_synth_bench)
