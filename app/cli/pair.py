"""predict and bokeh: one wide/tele pair in, a disparity (or depth) map or a bokeh picture out."""

from __future__ import annotations

import argparse
from pathlib import Path

from app.cli.options import DEFAULT_STORE, _add_backend_args, _pair, _rect
from app.geometry.working_size import DEFAULT_WORK_PIXELS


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


def _work_hw(wide, args) -> tuple[int, int] | None:
    """The working grid of ``--work-pixels`` for this wide image; None (its own size) for 0."""
    from app.geometry.working_size import MIN_WORK_PIXELS, work_hw_for_budget

    if args.work_pixels == 0:
        return None
    if args.work_pixels < MIN_WORK_PIXELS:
        raise SystemExit(f"error: --work-pixels must be 0 (the input's own size) or at least {MIN_WORK_PIXELS}")
    return work_hw_for_budget(wide.shape[:2], args.work_pixels)


def _run_pipeline(args):
    import json

    from app.errors import TeleWideError
    from app.geometry.rig_estimation import resolve_rig
    from app.inference.pipeline import PipelineRequest

    wide, tele = _read_image(args.wide), _read_image(args.tele)
    work_hw = _work_hw(wide, args)
    try:
        resolved = resolve_rig(wide, tele, args.zoom, args.tele_rect, args.rig, args.tele_x0)
        rig = resolved.rig
        if args.rig == "auto":  # say where the tele was found, as the service's X-Tele-Rig does
            print("tele rig: " + json.dumps(resolved.to_dict(), separators=(",", ":")))
        pipeline = _pipeline(args.store, args.backend, args.onnx_cache)
        args.mode = args.mode or pipeline.default_mode()
        stereo = pipeline.default_stereo(args.mode) if args.stereo == "auto" else args.stereo
        result = pipeline.run(PipelineRequest(wide, resolved.tele, rig, args.mode, stereo, work_hw))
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
    from app.geometry.working_size import format_hw

    timing = ", ".join(f"{k} {v:.0f} ms" for k, v in result.timings_ms.items())
    print(f"{args.out}: mode {result.mode}, stereo {result.stereo.value}, models "
          f"{', '.join(result.models) or 'none'}, working grid {format_hw(result.work_hw)}; {timing}")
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
        image = render_bokeh(wide, disparity, args.focus, strength=args.strength, max_radius=args.max_radius,
                             work_hw=_work_hw(wide, args))
    except TeleWideError as exc:
        raise SystemExit(f"error: {exc}") from None
    out = Path(args.out)
    out.write_bytes(formats.encode_png_rgb(image) if out.suffix.lower() == ".png" else formats.encode_jpeg_rgb(image))
    print(f"{out}: bokeh focused at {args.focus}")
    return 0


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
    p.add_argument("--work-pixels", type=int, default=DEFAULT_WORK_PIXELS,
                   help="working budget: a larger pair runs on a grid of at most this many pixels and comes back "
                        "at its own size, as the service does (TW_WORK_PIXELS); 0: its own size. "
                        f"Default {DEFAULT_WORK_PIXELS}")
    _add_backend_args(p)


def add_predict(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("predict", help="full-FOV disparity (or depth) for one wide/tele pair")
    p.add_argument("--wide", required=True)
    _add_pair_args(p)
    p.add_argument("--out", required=True, help="output file; the format follows its extension")
    p.add_argument("--format", choices=["png16", "npy", "pfm", "color", "ply"])
    p.add_argument("--focal-px", type=float)
    p.add_argument("--baseline-m", type=float)
    p.add_argument("--confidence", help="also write the confidence map here")
    p.set_defaults(func=cmd_predict, needs_tele=True)


def add_bokeh(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bokeh", help="render a bokeh of the wide image")
    p.add_argument("--wide", required=True)
    _add_pair_args(p)
    p.add_argument("--disparity", help="a precomputed disparity (.npy, KITTI PNG or PFM) instead of --tele")
    p.add_argument("--focus", required=True, type=lambda s: _pair(s, float), help="X,Y in wide pixels")
    p.add_argument("--out", required=True)
    p.add_argument("--strength", type=float, default=None)
    p.add_argument("--max-radius", type=float, default=None)
    p.set_defaults(func=cmd_bokeh)
