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
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_STORE = Path(__file__).resolve().parent.parent / "model_store"


def _pair(text: str, kind=int, n: int = 2) -> tuple:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != n:
        raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {text!r}")
    try:
        return tuple(kind(p) for p in parts)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _rect(text: str) -> tuple[int, int, int, int]:
    return _pair(text, int, 4)


def _hw(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HxW such as 192x640, got {text!r}") from None
    return h, w


def _read_image(path: str):
    import cv2

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise SystemExit(f"error: cannot read an image from {path!r}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _pipeline(store: Path, backend: str = "torch", onnx_cache: Path | None = None):
    from app.inference.pipeline import Pipeline
    from app.inference.registry import ModelRegistry

    return Pipeline(ModelRegistry.load(store, backend=backend, onnx_cache=onnx_cache))


def _run_pipeline(args):
    import json

    from app.errors import TeleWideError
    from app.geometry.rig_estimation import resolve_rig
    from app.inference.pipeline import PipelineRequest

    wide, tele = _read_image(args.wide), _read_image(args.tele)
    try:
        resolved = resolve_rig(wide, tele, args.zoom, args.tele_rect, args.rig, args.tele_x0)
        rig = resolved.rig
        if args.rig == "auto":  # say where the tele was found, as the service's X-Tele-Rig does
            print("tele rig: " + json.dumps(resolved.to_dict(), separators=(",", ":")))
        pipeline = _pipeline(args.store, args.backend, args.onnx_cache)
        args.mode = args.mode or pipeline.default_mode()
        stereo = pipeline.default_stereo(args.mode) if args.stereo == "auto" else args.stereo
        result = pipeline.run(PipelineRequest(wide, resolved.tele, rig, args.mode, stereo))
    except TeleWideError as exc:
        raise SystemExit(f"error: {exc}") from None
    except ValueError as exc:  # RigError and friends
        raise SystemExit(f"error: {exc}") from None
    return wide, rig, result


def cmd_predict(args) -> int:
    from app import formats
    from app.geometry import disparity_to_depth_m

    wide, rig, result = _run_pipeline(args)
    fmt = args.format or formats.format_from_path(args.out)
    values = result.disparity
    if (args.focal_px is None) != (args.baseline_m is None):
        raise SystemExit("error: give both --focal-px and --baseline-m, or neither")
    if fmt == "ply":
        if args.focal_px is None:
            raise SystemExit("error: a PLY point cloud needs --focal-px and --baseline-m")
        depth = disparity_to_depth_m(values, args.focal_px, args.baseline_m)
        data = formats.encode_ply(*formats.depth_to_points(depth, wide, args.focal_px))
    else:
        if args.focal_px is not None:
            values = disparity_to_depth_m(values, args.focal_px, args.baseline_m)
            if fmt == "png16":
                raise SystemExit("error: depth in metres does not fit KITTI's disparity PNG; use .npy or .pfm")
        data = formats.encode_map(values, fmt)
    Path(args.out).write_bytes(data)
    if args.confidence:
        Path(args.confidence).write_bytes(formats.encode_map(result.confidence, formats.format_from_path(
            args.confidence) if not args.confidence.endswith(".png") else "color"))
    timing = ", ".join(f"{k} {v:.0f} ms" for k, v in result.timings_ms.items())
    print(f"{args.out}: mode {result.mode}, stereo {result.stereo.value}, models "
          f"{', '.join(result.models) or 'none'}; {timing}")
    return 0


def cmd_bokeh(args) -> int:
    from app import formats
    from app.errors import TeleWideError
    from app.render import render_bokeh

    wide = _read_image(args.wide)
    if args.disparity:
        try:
            disparity = formats.decode_disparity_upload(Path(args.disparity).read_bytes())
        except ValueError as exc:
            raise SystemExit(f"error: {args.disparity}: {exc}") from None
        if disparity.shape != wide.shape[:2]:
            raise SystemExit(f"error: disparity is {disparity.shape[1]}x{disparity.shape[0]}, the wide image "
                             f"{wide.shape[1]}x{wide.shape[0]}")
    else:
        _, _, result = _run_pipeline(args)
        disparity = result.disparity
    try:
        image = render_bokeh(wide, disparity, args.focus, strength=args.strength, max_radius=args.max_radius)
    except TeleWideError as exc:
        raise SystemExit(f"error: {exc}") from None
    out = Path(args.out)
    out.write_bytes(formats.encode_png_rgb(image) if out.suffix.lower() == ".png" else formats.encode_jpeg_rgb(image))
    print(f"{out}: bokeh focused at {args.focus}")
    return 0


def cmd_serve(args) -> int:
    import os

    from app.deploy import record_stop_signals

    # Before the host's imports (a third of a second for uvicorn's, seconds for Ray's).
    stop_signals = record_stop_signals()
    if args.store:
        os.environ["TW_MODEL_STORE"] = str(args.store)
    if args.backend:
        os.environ["TW_BACKEND"] = args.backend
    if args.onnx_cache:
        os.environ["TW_ONNX_CACHE"] = str(args.onnx_cache)
    if args.engine == "ray":
        try:
            from app.deploy.ray_serve import serve_forever
        except ModuleNotFoundError as exc:
            if (exc.name or "").split(".")[0] != "ray":
                raise
            raise SystemExit("error: --engine ray needs Ray Serve, an optional extra: "
                             "pip install -c constraints.txt '.[ray]'") from None

        return serve_forever(args.host, args.port, args.serve_config, args.store, stop_signals=stop_signals)
    from app.deploy.local import main as serve_local

    serve_local(args.host, args.port, args.log_level, stop_signals=stop_signals)


def cmd_synth(args) -> int:
    from app.synth.cache import write_cache

    write_cache(Path(args.out), args.split, args.n, tuple(args.families.split(",")), args.hw, args.zoom)
    return 0


def cmd_train(args) -> int:
    from app.training.config import load_train_config
    from app.training.trainer import train

    cfg = load_train_config(args.config)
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


def cmd_openapi(args) -> int:
    from app.api.export_openapi import OPENAPI_PATH, export

    return export(args.out or OPENAPI_PATH, args.check)


def cmd_synth_preview(args) -> int:
    from app.synth.preview import write_preview

    write_preview(args.out, args.hw, [int(s) for s in args.seeds.split(",")], args.families.split(","))
    return 0


def cmd_synth_bench(args) -> int:
    from app.synth.bench import report

    report(tuple(args.families.split(",")), args.hw, args.n)
    return 0


def cmd_tune(args) -> int:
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


def cmd_demo_examples(args) -> int:
    from app.demo_examples import EXAMPLES_DIR, write_examples

    write_examples(args.out or EXAMPLES_DIR)
    return 0


def cmd_bench_nets(args) -> int:
    from app.nets.benchmark import main as bench

    bench(args.runs)
    return 0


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


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", default="torch", choices=["torch", "onnxruntime"],
                   help="what runs the networks: PyTorch, or their ONNX graphs in ONNX Runtime (the .[onnx] "
                        "extra; exported once per weights sha256, docs/onnx.md)")
    p.add_argument("--onnx-cache", type=Path, default=None,
                   help="where ONNX graphs are exported to (default ~/.cache/tele-wide-depth/onnx)")


def _add_pair_args(p: argparse.ArgumentParser) -> None:
    from app.inference.modes import DEFAULT_MODE, FUSION_MODES

    p.add_argument("--tele", help="tele image (PNG or JPEG)")
    p.add_argument("--mode", default=None, choices=sorted(FUSION_MODES),
                   help=f"default {DEFAULT_MODE} when its models are in the store, else prop")
    p.add_argument("--stereo", default="auto", choices=["auto", "learned", "classical"],
                   help="auto: classical when the mode can run with it, else learned")
    p.add_argument("--zoom", type=float, default=2.0)
    p.add_argument("--tele-rect", type=_rect, default=None, help="x0,y0,x1,y1 of the tele FOV in wide pixels")
    p.add_argument("--rig", default="nominal", choices=["nominal", "auto"],
                   help="nominal: --tele-rect, else the centred W/zoom rectangle; auto: estimate scale, roll and "
                        "vertical offset from the images around it and rectify the tele (docs/rig.md)")
    p.add_argument("--tele-x0", type=float, default=None,
                   help="with --rig auto: the tele FOV's left edge at infinity, wide px (a calibration)")
    p.add_argument("--store", type=Path, default=DEFAULT_STORE, help="model store folder")
    _add_backend_args(p)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m app", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("predict", help="full-FOV disparity (or depth) for one wide/tele pair")
    p.add_argument("--wide", required=True)
    _add_pair_args(p)
    p.add_argument("--out", required=True, help="output file; the format follows its extension")
    p.add_argument("--format", choices=["png16", "npy", "pfm", "color", "ply"])
    p.add_argument("--focal-px", type=float)
    p.add_argument("--baseline-m", type=float)
    p.add_argument("--confidence", help="also write the confidence map here")
    p.set_defaults(func=cmd_predict, needs_tele=True)

    p = sub.add_parser("bokeh", help="render a bokeh of the wide image")
    p.add_argument("--wide", required=True)
    _add_pair_args(p)
    p.add_argument("--disparity", help="a precomputed disparity (.npy, KITTI PNG or PFM) instead of --tele")
    p.add_argument("--focus", required=True, type=lambda s: _pair(s, float), help="X,Y in wide pixels")
    p.add_argument("--out", required=True)
    p.add_argument("--strength", type=float, default=None)
    p.add_argument("--max-radius", type=float, default=None)
    p.set_defaults(func=cmd_bokeh)

    p = sub.add_parser("serve", help="run the REST service")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--engine", choices=["local", "ray"], default="local")
    p.add_argument("--serve-config", type=Path, default=None,
                   help="--engine ray: the Serve config (default docker/ray/serve.yaml)")
    p.add_argument("--store", type=Path, default=None)
    p.add_argument("--log-level", default="info")
    p.add_argument("--backend", default=None, choices=["torch", "onnxruntime"],
                   help="sets TW_BACKEND: what runs the networks in the workers (default torch)")
    p.add_argument("--onnx-cache", type=Path, default=None, help="sets TW_ONNX_CACHE")
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("synth", help="cache synthetic tele-wide samples to disk")
    p.add_argument("--split", default="train", choices=["train", "val", "test"])
    p.add_argument("--n", type=int, required=True)
    p.add_argument("--hw", type=_hw, default=(192, 640))
    p.add_argument("--zoom", type=float, default=2.0)
    p.add_argument("--families", default="street,indoor,layers")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=cmd_synth)

    p = sub.add_parser("train", help="train a network from a YAML config")
    p.add_argument("--config", required=True, type=Path)
    p.add_argument("--resume", action="store_true", help="continue exactly from the run folder's last checkpoint")
    p.add_argument("--max-minutes", type=float, default=None, help="stop cleanly (with a checkpoint) after this long")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("promote", help="copy a trained model version (e.g. an ablation arm's) into the model store")
    p.add_argument("source", type=Path, help="a version folder, e.g. runs/ablation/ARM/store/NAME/0.0.1")
    p.add_argument("--version", required=True, help="the version it gets in the store")
    p.add_argument("--store", type=Path, default=Path("model_store"))
    p.add_argument("--how", required=True, help="why this one: recorded in training.promoted_from")
    p.add_argument("--notes", default=None, help="replaces the manifest's notes (shortfalls, selection)")
    p.set_defaults(func=cmd_promote)

    p = sub.add_parser("prepare", help="write the prepared training samples a train config reads (resumable)")
    p.add_argument("--config", required=True, type=Path)
    p.add_argument("--workers", type=int, default=2, help="processes rendering samples in parallel")
    p.set_defaults(func=cmd_prepare)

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
    p.add_argument("--write-cards", action="store_true",
                   help="record the measured rows in the model cards of model_store/ (manifest metrics)")
    _add_backend_args(p)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("real-check", help="disparity pictures of every mode on real photographs (no ground truth)")
    p.add_argument("--split", default="dev", choices=["dev", "held-out"])
    p.add_argument("--out", type=Path, default=None, help="default docs/images/real_check_<split>.jpg")
    p.add_argument("--store", type=Path, default=DEFAULT_STORE)
    _add_backend_args(p)
    p.set_defaults(func=cmd_real_check)

    p = sub.add_parser("openapi", help="write openapi.yaml from the app, or check it")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--check", action="store_true", help="compare instead of writing; exit 1 if it differs")
    p.set_defaults(func=cmd_openapi)

    families = "street,indoor,layers"
    p = sub.add_parser("synth-preview", help="contact sheet of synthetic samples (wide, tele, disparity, occlusion)")
    p.add_argument("out")
    p.add_argument("--hw", type=_hw, default=None, help="HxW; the family default when omitted")
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--families", default=families)
    p.set_defaults(func=cmd_synth_preview)

    p = sub.add_parser("synth-bench", help="time synthetic sample generation per family")
    p.add_argument("--hw", type=_hw, default=None)
    p.add_argument("--n", type=int, default=10)
    p.add_argument("--families", default=families)
    p.set_defaults(func=cmd_synth_bench)

    p = sub.add_parser("tune", help="choose the classical SGBM/completion defaults on synthetic val data, or "
                                    "measure them on the test split and Motorcycle (docs/tuning.md)")
    p.add_argument("what", choices=("tune", "measure", "real"))
    p.add_argument("--n", type=int, default=24, help="number of synthetic seeds")
    p.add_argument("--root", type=Path, default=None, help="real: the real stereo folder")
    p.add_argument("--measure", action="store_true", help="real: measure the defaults on a split")
    p.add_argument("--split", choices=("train", "val"), default="val", help="real --measure: which split")
    p.add_argument("--street", action="store_true",
                   help="real: rounds 8-9 only, the street sides and the holes' fill from today's defaults")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("demo-examples", help="write the demo page's example pairs (app/static/examples)")
    p.add_argument("--out", type=Path, default=None)
    p.set_defaults(func=cmd_demo_examples)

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

    p = sub.add_parser("bench-nets", help="CPU timings, training throughput and sizes of the networks")
    p.add_argument("--runs", type=int, default=5)
    p.set_defaults(func=cmd_bench_nets)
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


if __name__ == "__main__":
    sys.exit(main())
