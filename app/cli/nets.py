"""export and bench-nets: the shipped networks as ONNX graphs, and their CPU timings and sizes."""

from __future__ import annotations

import argparse
from pathlib import Path

from app.cli.options import DEFAULT_STORE


def cmd_export(args) -> int:
    import logging

    from app.errors import ModelIntegrityError
    from app.inference.onnx_files import default_cache

    try:
        from app.inference.onnx_export import export_store
    except ModuleNotFoundError as exc:
        raise SystemExit(f"error: ONNX export needs the optional extra: pip install -c constraints.txt '.[onnx]' "
                         f"({exc})") from None
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    logging.getLogger("app").setLevel(logging.INFO)  # our progress, not the exporter's optimiser notes
    try:
        bundles = export_store(args.store, args.out, args.model, args.onnx_cache or default_cache())
    except (KeyError, ModelIntegrityError) as exc:
        raise SystemExit(f"error: {exc}") from None
    for bundle in bundles:
        for graph in bundle.graphs.values():
            worst = max(max(v for k, v in r["max_abs_diff"].items() if k.endswith("disparity"))
                        for r in graph.manifest["verified"])
            print(f"{graph.path}  sha256 {graph.sha256[:12]}  {graph.manifest['sizes']['rule']}; "
                  f"max |ORT - torch| {worst:.2g} px")
    return 0


def cmd_bench_nets(args) -> int:
    from app.nets.benchmark import main as bench

    bench(args.runs)
    return 0


def add_export(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write every shipped network as ONNX, with a JSON manifest beside each "
                                      "file (docs/onnx.md)")
    p.add_argument("what", choices=["onnx"])
    p.add_argument("--model", action="append", default=None,
                   help="only this model of the store (repeatable); default every model")
    p.add_argument("--out", type=Path, default=None,
                   help="write OUT/<name>/<version>/onnx/ (OUT = the model store ships them with the model); "
                        "default: the cache the onnxruntime backend reads")
    p.add_argument("--store", type=Path, default=DEFAULT_STORE)
    p.add_argument("--onnx-cache", type=Path, default=None, help="the cache, when --out is not given")
    p.set_defaults(func=cmd_export)


def add_bench_nets(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench-nets", help="CPU timings, training throughput and sizes of the networks")
    p.add_argument("--runs", type=int, default=5)
    p.set_defaults(func=cmd_bench_nets)
