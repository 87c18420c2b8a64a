"""Accuracy at phone size: real pairs upscaled, answered on the working grid, scored at the upscaled size.

    python benchmarks/upscaled_accuracy.py --root ../shared/realstereo
    python benchmarks/upscaled_accuracy.py --root ../shared/realstereo --split train \\
        --work-pixels 500000,1000000 --upsample bilinear,jbu,fast_guided,guided,joint_bilateral,fgs

For each real pair (Middlebury rooms upscaled ``--room-factor`` times, KITTI frames ``--kitti-factor``
times; bicubic, both views, then the paper's tele-wide sample of the upscaled pair, as the evaluation builds
it at the native size) it reports D1-all of the default answer (``--mode``, ``--stereo``) at the native size
and at the upscaled size, where the ground truth is upscaled too (nearest, every value times the factor).
The upscaled pair runs through :meth:`Pipeline.run` with a working grid, as the service runs a pair larger
than its budget: down to the grid, every stage there, and back up with each ``--upsample`` method (the
stages run again for each; they give the same map every time).

The target (issue 23): upscaled D1-all <= native D1-all + 1 point, per pair. D1's 3-px floor does not scale
with the picture: an error of 1 native pixel is 3 px at 3x, so the upscaled score is the stricter one on
small disparities (the far pixels of a street). Each row therefore also gives ``d1_same_test``: D1 of the
upscaled answer with the floor at 3 px times the factor, i.e. the native test applied to the answer divided
by the factor; it says whether the answer is as good as the native one, where ``d1_upscaled`` says how it
scores on the stricter test. ``d1_native_upscaled`` is the native answer itself resized to the upscaled size
(bilinear, values times the factor) and scored on the stricter test: what the native pair's answer reaches
there, the reference for the literal target (an answer at the upscaled size has the native pair's
information and no more). ``d1_edges`` is the same test on the labelled pixels within two native pixels of
a depth edge of the ground truth (a jump of more than 10 % between neighbours): where the upsampling
methods differ.

The default scenes are the real validation split's rooms and KITTI frames (``--split val``; ``train``
holds others, for choosing settings). Nothing is tuned here; Motorcycle is never used.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))

SCENES = {
    "val": {"rooms": ["middlebury2003_cones", "middlebury2005_Art_third", "middlebury2005_Laundry_third",
                      "middlebury2006_Wood2_half"],
            "kitti": ["kitti2012_000004", "kitti2012_000007", "kitti2012_000010", "kitti2012_000018",
                      "kitti2015_000005"]},
    "train": {"rooms": ["middeval3Q_Adirondack", "middeval3Q_Playtable", "middeval3Q_Recycle",
                        "middlebury2005_Books_third", "middlebury2006_Bowling2_third"],
              "kitti": ["kitti2012_000001", "kitti2012_000005", "kitti2012_000006", "kitti2012_000008",
                        "kitti2012_000012"]},
}


def upscaled_sample(root: Path, scene, factor: int):
    """The paper's tele-wide sample of a real pair upscaled ``factor`` times (views bicubic, ground truth
    nearest and times ``factor``)."""
    from app.training.datasets import from_stereo_pair, read_rgb
    from app.training.realstereo import _read_gt

    folder = root / scene.name
    left, right = read_rgb(folder / "left.png"), read_rgb(folder / "right.png")
    H, W = left.shape[:2]
    size = (W * factor, H * factor)
    gt = cv2.resize(_read_gt(folder, scene), size, interpolation=cv2.INTER_NEAREST) * np.float32(factor)
    return from_stereo_pair(cv2.resize(left, size, interpolation=cv2.INTER_CUBIC),
                            cv2.resize(right, size, interpolation=cv2.INTER_CUBIC), gt, scene.name + f"@{factor}x")


def completion_scaled_to_grid(config, work_hw: tuple[int, int], reference_pixels: int = 300_000):
    """``config`` with its pixel settings scaled to a working grid as SGBM's search range is
    (:meth:`SgbmConfig.on_work_grid`): lengths times the grid's linear size over a ``reference_pixels``
    picture's, areas times its square. The experiment of ``--scaled-completion``; measured worse on the
    rooms (docs/working-resolution.md, *Choosing the budget*), so the pipeline does not do it."""
    from dataclasses import replace

    k = float(np.sqrt(work_hw[0] * work_hw[1] / reference_pixels))
    planes, geo, seg = config.planes, config.geodesic, config.segments
    planes = replace(planes, inlier_px=planes.inlier_px * k,
                     street=replace(planes.street, road_tol_px=planes.street.road_tol_px * k))
    geo = replace(geo, cutoff_px=geo.cutoff_px * k, blur_px=geo.blur_px * k)
    seg = replace(seg, k=seg.k * k, sigma=seg.sigma * k, min_size=int(round(seg.min_size * k * k)),
                  huber_px=seg.huber_px * k)
    return replace(config, planes=planes, geodesic=geo, segments=seg, decay_px=config.decay_px * k)


def edge_band(gt: np.ndarray, factor: int) -> np.ndarray:
    """(H, W) bool: the pixels within ``2 * factor`` pixels of a depth edge of ``gt`` (NaN = unlabelled): a
    3x3 neighbourhood whose values differ by more than 10 % of the smallest."""
    from app.geometry.resample import fill_invalid_nearest

    filled = fill_invalid_nearest(np.where(np.isfinite(gt), gt, np.nan).astype(np.float32))
    hi = cv2.dilate(filled, np.ones((3, 3), np.uint8))
    lo = cv2.erode(filled, np.ones((3, 3), np.uint8))
    edges = ((hi - lo) > 0.1 * np.maximum(lo, 1e-3)).astype(np.uint8)
    size = 4 * factor + 1
    return cv2.dilate(edges, np.ones((size, size), np.uint8)) > 0


def main(argv: list[str] | None = None) -> int:
    from app.evaluation.metrics import evaluate_map, labelled_mask, pixel_errors
    from app.fusion.completion.config import CompletionConfig
    from app.fusion.upsampling import UPSAMPLERS, UpsampleConfig
    from app.geometry.working_size import DEFAULT_WORK_PIXELS, format_hw, work_hw_for_budget
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry
    from app.training.realstereo import read_real_scene, read_scene_table

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=REPO.parent / "shared" / "realstereo")
    ap.add_argument("--split", choices=sorted(SCENES), default="val", help="which default scene list")
    ap.add_argument("--scenes", default=None, help="comma-separated scene names instead of the split's list")
    ap.add_argument("--room-factor", type=int, default=6)
    ap.add_argument("--kitti-factor", type=int, default=3)
    ap.add_argument("--mode", default="auto")
    ap.add_argument("--stereo", default="classical")
    ap.add_argument("--work-pixels", default=str(DEFAULT_WORK_PIXELS),
                    help="comma-separated working budgets (pixels); default: TW_WORK_PIXELS's default")
    ap.add_argument("--upsample", default=UpsampleConfig().method,
                    help=f"comma-separated methods of {', '.join(UPSAMPLERS)}")
    ap.add_argument("--store", type=Path, default=REPO / "model_store")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None, help="write every row here")
    ap.add_argument("--scaled-completion", action="store_true",
                    help="the upscaled runs' completion settings scaled to the grid (completion_scaled_to_grid)")
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    table = {s.name: s for s in read_scene_table(args.root)}
    names = args.scenes.split(",") if args.scenes else SCENES[args.split]["rooms"] + SCENES[args.split]["kitti"]
    budgets = [int(v) for v in args.work_pixels.split(",")]
    methods = args.upsample.split(",")
    registry = ModelRegistry.load(args.store)
    pipeline = Pipeline(registry)
    pipelines = {m: Pipeline(registry, upsample=UpsampleConfig(method=m)) for m in methods}
    stereo = StereoSource(args.stereo)
    rows = []
    print(f"mode={args.mode} stereo={args.stereo}; D1-all %, native -> upscaled (working grid, upsampling)")
    for name in names:
        scene = table[name]
        factor = args.kitti_factor if scene.kind == "kitti" else args.room_factor
        native = read_real_scene(args.root, scene)
        t0 = time.perf_counter()
        res = pipeline.run(PipelineRequest(native.wide, native.tele, native.rig, args.mode, stereo))
        native_s = time.perf_counter() - t0
        d1_native = evaluate_map(res.disparity, native.disparity, native.rig)["d1_all"]
        up = upscaled_sample(args.root, scene, factor)
        H, W = up.rig.wide_hw
        native_up = cv2.resize(res.disparity, (W, H), interpolation=cv2.INTER_LINEAR) * np.float32(factor)
        d1_native_up = evaluate_map(native_up, up.disparity, up.rig)["d1_all"]
        near_edges = labelled_mask(up.disparity) & edge_band(up.disparity, factor)
        del native
        for budget in budgets:
            work_hw = work_hw_for_budget(up.rig.wide_hw, budget)
            for method in methods:
                t0 = time.perf_counter()
                runner = pipelines[method]
                if args.scaled_completion:
                    runner = Pipeline(registry, upsample=UpsampleConfig(method=method),
                                      surround=completion_scaled_to_grid(CompletionConfig(), work_hw),
                                      hole_selector=runner.hole_selector)
                full = runner.run(PipelineRequest(up.wide, up.tele, up.rig, args.mode, stereo, work_hw))
                work_s = time.perf_counter() - t0
                up_s = full.timings_ms["upsample"] / 1000
                d1 = evaluate_map(full.disparity, up.disparity, up.rig)["d1_all"]
                _, wrong = pixel_errors(full.disparity / np.float32(factor), up.disparity / np.float32(factor))
                d1_same = 100.0 * float(wrong[labelled_mask(up.disparity)].mean())
                d1_edges = 100.0 * float(wrong[near_edges].mean())
                row = {"scene": name, "kind": scene.kind, "factor": factor, "size": format_hw(up.rig.wide_hw),
                       "work_pixels": budget, "work_size": format_hw(work_hw), "upsample": method,
                       "mode": res.mode, "mode_upscaled": full.mode, "d1_native": round(d1_native, 2),
                       "d1_upscaled": round(d1, 2), "delta": round(d1 - d1_native, 2),
                       "d1_native_upscaled": round(d1_native_up, 2),
                       "delta_native_upscaled": round(d1 - d1_native_up, 2),
                       "d1_same_test": round(d1_same, 2), "delta_same_test": round(d1_same - d1_native, 2),
                       "d1_edges": round(d1_edges, 2),
                       "native_s": round(native_s, 3), "run_s": round(work_s, 3), "upsample_s": round(up_s, 3)}
                rows.append(row)
                print(f"{name:32s} {factor}x {row['size']:>10s} work {row['work_size']:>9s} {method:16s} "
                      f"{d1_native:6.2f} -> {d1:6.2f} ({d1 - d1_native:+.2f}; native answer upscaled "
                      f"{d1_native_up:6.2f}, {d1 - d1_native_up:+.2f}; same test {d1_same:6.2f}, "
                      f"{d1_same - d1_native:+.2f}; near edges {d1_edges:6.2f})  modes {res.mode}/{full.mode}  "
                      f"run {work_s:.2f} s, of it upsample {up_s:.2f} s", flush=True)
    print("\nmean D1-all change, and the worst pair, per budget and method (points):")
    for budget in budgets:
        for method in methods:
            sel = [r for r in rows if r["work_pixels"] == budget and r["upsample"] == method]
            for kind in ("middlebury", "kitti"):
                k = [r for r in sel if r["kind"] == kind]
                if k:
                    worst = max(k, key=lambda r: r["delta"])
                    worst_same = max(k, key=lambda r: r["delta_same_test"])
                    worst_ref = max(k, key=lambda r: r["delta_native_upscaled"])
                    print(f"  {budget:>8d} px {method:16s} {kind:10s} mean {statistics.mean(r['delta'] for r in k):+.2f}"
                          f"  worst {worst['delta']:+.2f} ({worst['scene']}); against the native answer "
                          f"upscaled: mean {statistics.mean(r['delta_native_upscaled'] for r in k):+.2f}, "
                          f"worst {worst_ref['delta_native_upscaled']:+.2f} ({worst_ref['scene']}); "
                          f"same test: mean "
                          f"{statistics.mean(r['delta_same_test'] for r in k):+.2f}, worst "
                          f"{worst_same['delta_same_test']:+.2f} ({worst_same['scene']}); near edges "
                          f"{statistics.mean(r['d1_edges'] for r in k):.2f}; upsample "
                          f"{statistics.median(r['upsample_s'] for r in k):.2f} s median")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
