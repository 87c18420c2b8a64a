"""Rig estimation benchmark (issue 14): rig=auto on real pairs whose tele was perturbed like a phone's.

    python benchmarks/rig_bench.py --root ../shared/realstereo                 # val split + Motorcycle
    python benchmarks/rig_bench.py --root ../shared/realstereo --split train   # where the limits were chosen
    python benchmarks/rig_bench.py --no-d1 --per-scene 8                       # estimation only, fast

Each real pair (left = wide, right = the tele's camera; the paper's centred half-size crop is the nominal
tele) gets ``--per-scene`` perturbed teles, rendered from the right image
(:func:`app.geometry.tele_mapping.render_tele`): the tele FOV scaled by U(0.95, 1.05) about its nominal
centre, rolled by U(-1, 1) deg and shifted vertically by U(-5, 5) % of its height. Every case is seeded
by the scene's name, so a run is repeatable. Printed:

* **estimation**: the share of cases whose estimated scale is within 0.2 %, roll within 0.05 deg and
  rectangle top and bottom edges within 1 wide px of the planted ones (the targets: >= 95 %), and the
  same against the planted perturbation composed with the pair's *own* rig (the estimate on its
  unperturbed pair): real datasets' rectification leaves scene-consistent row errors of that size, which
  the planted truth does not know about. Refusals (422 in the service) are counted apart.
* **D1-all** of the default mode with the centred rig (what a client without ``tele_rect`` gets today),
  with the true (planted) rig and with ``rig=auto``, pixel-weighted over the cases; the target: auto
  within 1 point of the true rig and far better than the centred one. Also the unperturbed pairs with
  the centred rig and with rig=auto (does auto as the default cost anything when the rig is perfect?).
* **time**: estimation plus rectification against the pipeline, on the 1242x375-class (KITTI) pairs; the
  target: under 10 %.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))

SCALE_RANGE = (0.95, 1.05)
ROTATION_DEG = 1.0
SHIFT_Y_FRAC = 0.05
TARGETS = {"scale": 0.002, "rotation_deg": 0.05, "edge_px": 1.0}


@dataclass(frozen=True)
class Case:
    scene: str
    kind: str
    index: int  # 0 = the unperturbed pair
    scale_factor: float
    rotation_deg: float
    shift_y_px: float


def draw_cases(scene: str, kind: str, rect_h: int, n: int) -> list[Case]:
    """The unperturbed pair and ``n`` perturbations, seeded by the scene's name."""
    rng = np.random.default_rng(zlib.crc32(scene.encode()))
    out = [Case(scene, kind, 0, 1.0, 0.0, 0.0)]
    for i in range(1, n + 1):
        out.append(Case(scene, kind, i, float(rng.uniform(*SCALE_RANGE)),
                        float(rng.uniform(-ROTATION_DEG, ROTATION_DEG)),
                        float(rng.uniform(-SHIFT_Y_FRAC, SHIFT_Y_FRAC) * rect_h)))
    return out


def load_pair(root: str | None, scene: str):
    """(wide, right, gt disparity, nominal rig, kind) of a realstereo scene or 'motorcycle'."""
    from app.training.datasets import from_stereo_pair, read_rgb

    if scene == "motorcycle":
        from skimage.data import stereo_motorcycle

        left, right, disp = stereo_motorcycle()
        d = np.asarray(disp, np.float32)
        d[~np.isfinite(d)] = np.nan
        s = from_stereo_pair(left, right, d, "motorcycle")
        return s.wide, np.ascontiguousarray(right), s.disparity, s.rig, "motorcycle"
    from app.training.realstereo import read_real_scene, read_scene_table

    sc = next(s for s in read_scene_table(root) if s.name == scene)
    s = read_real_scene(root, sc)
    return s.wide, read_rgb(Path(root) / scene / "right.png"), s.disparity, s.rig, sc.kind


def _errors(est, H_true: np.ndarray, tele_hw) -> dict[str, float]:
    from app.geometry.homography import map_centre_scale_rotation, map_rect_px

    _, s_true, r_true = map_centre_scale_rotation(H_true, tele_hw)
    t = map_rect_px(H_true, tele_hw)
    e = est.rect_px
    return {"scale": est.scale / s_true - 1, "rotation_deg": est.rotation_deg - r_true,
            "top_px": e[1] - t[1], "bottom_px": e[3] - t[3]}


def _within(err: dict[str, float]) -> bool:
    return (abs(err["scale"]) <= TARGETS["scale"] and abs(err["rotation_deg"]) <= TARGETS["rotation_deg"]
            and abs(err["top_px"]) <= TARGETS["edge_px"] and abs(err["bottom_px"]) <= TARGETS["edge_px"])


_PIPE = None


def _pipeline(store: str):
    global _PIPE
    if _PIPE is None:
        from app.inference.pipeline import Pipeline
        from app.inference.registry import ModelRegistry

        _PIPE = Pipeline(ModelRegistry.load(store))
    return _PIPE


def run_scene(job: dict) -> list[dict]:
    """Every case of one scene (runs in a worker process)."""
    import cv2
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    from app.evaluation.metrics import MetricAccumulator
    from app.geometry.rig_estimation import auto_rig, estimate_rig
    from app.geometry.errors import RigUnreliable
    from app.geometry.tele_mapping import perturbed_map, rectified_rig, rectify_tele, render_tele, rig_tele_to_wide
    from app.inference.pipeline import PipelineRequest

    from app.geometry.rig_estimation import RigEstimationConfig

    config = RigEstimationConfig(**job.get("estimator", {}))
    wide, right, gt, nominal, kind = load_pair(job["root"], job["scene"])
    s0 = float(rig_tele_to_wide(nominal)[0, 0])
    pipe = _pipeline(job["store"]) if job["d1"] else None
    if pipe is not None:
        mode = pipe.default_mode()
        stereo = pipe.default_stereo(mode)

    def d1(tele, rig) -> dict:
        t = time.perf_counter()
        res = pipe.run(PipelineRequest(wide, tele, rig, mode, stereo))
        ms = (time.perf_counter() - t) * 1000
        acc = MetricAccumulator()
        acc.add(res.disparity, gt, rig)
        r = acc.result()
        return {"n": r["n_all"], "wrong": r["d1_all"] * r["n_all"] / 100, "ms": ms}

    own = None
    rows = []
    for case in draw_cases(job["scene"], kind, nominal.rect_hw[0], job["per_scene"]):
        H_true = perturbed_map(nominal, case.scale_factor, case.rotation_deg, case.shift_y_px)
        tele = render_tele(right, H_true, nominal.tele_hw) if case.index else np.ascontiguousarray(right[nominal.slices])
        est = estimate_rig(wide, tele, nominal, config=config)
        row = {"scene": case.scene, "kind": kind, "case": case.index, "scale_factor": case.scale_factor,
               "rotation_deg": case.rotation_deg, "shift_y_px": case.shift_y_px, "wide_hw": list(wide.shape[:2]),
               "reliable": est.reliable, "reason": est.reason, "inliers": est.inliers, "model": est.model,
               "x_source": est.x_source, "residual_px": est.residual_px}
        row["err"] = _errors(est, H_true, nominal.tele_hw)
        row["ok"] = _within(row["err"])
        if case.index == 0:
            own = est.H
            # The mirror test: mirror both images and swap their roles. A row misalignment that the pair
            # itself has keeps the sign of its roll and flips that of its scale; one that the method made
            # up from the scene's parallax would do the opposite (the mirrored world is a valid rig too).
            mirrored = estimate_rig(np.ascontiguousarray(right[:, ::-1]),
                                    np.ascontiguousarray(wide[:, ::-1][nominal.slices]), nominal, config=config)
            row["mirror"] = {"scale": [est.scale / s0 - 1, mirrored.scale / s0 - 1],
                             "rotation_deg": [est.rotation_deg, mirrored.rotation_deg]}
        # the planted map composed with the pair's own rig: what the images really are
        H_own = own @ np.linalg.inv(rig_tele_to_wide(nominal)) @ H_true
        row["err_own"] = _errors(est, H_own, nominal.tele_hw)
        row["ok_own"] = _within(row["err_own"])
        if pipe is not None:
            try:
                t1 = time.perf_counter()
                rig_a, tele_a, _ = auto_rig(wide, tele, nominal, config=config)
                row["auto_ms"] = (time.perf_counter() - t1) * 1000
                row["d1_auto"] = d1(tele_a, rig_a)
            except RigUnreliable:
                row["d1_auto"] = None
            row["d1_centred"] = d1(tele, nominal)
            if case.index:
                rig_t = rectified_rig(H_true, nominal.wide_hw, nominal.tele_hw)
                row["d1_true"] = d1(rectify_tele(tele, H_true, rig_t), rig_t)
            else:
                row["d1_true"] = row["d1_centred"]
        else:
            row["auto_ms"] = est.time_ms  # estimation only (no rectification without a pipeline run)
        rows.append(row)
    return rows


def rendered_check(n_scenes: int, per_scene: int) -> None:
    """The estimator alone on rendered scenes with exact rectification (``app.synth``, street and indoor
    families of the train seeds): no dataset's own row errors, so the planted rig is the truth."""
    from app.geometry import TeleWideRig
    from app.geometry.rig_estimation import estimate_rig
    from app.geometry.tele_mapping import perturbed_map, render_tele
    from app.synth import make_sample, split_seeds

    hw = (375, 1242)
    errs = []
    for family in ("street", "indoor"):
        for seed in split_seeds("train", n_scenes):
            full = make_sample(seed, family, hw=hw, tele_rect=(0, 0, hw[1], hw[0]), tele_hw=hw, camera_effects=False)
            nominal = TeleWideRig.centred(hw, 2.0, tele_hw=TeleWideRig.centred(hw).rect_hw)
            for case in draw_cases(f"{family}-{seed}", family, nominal.rect_hw[0], per_scene)[1:]:
                H = perturbed_map(nominal, case.scale_factor, case.rotation_deg, case.shift_y_px)
                est = estimate_rig(full.wide, render_tele(full.tele, H, nominal.tele_hw), nominal)
                e = _errors(est, H, nominal.tele_hw)
                errs.append([abs(e["scale"]) * 100, abs(e["rotation_deg"]), max(abs(e["top_px"]), abs(e["bottom_px"])),
                             float(est.reliable and _within(e))])
    a = np.array(errs)
    print(f"\n## Rendered scenes with exact rectification ({len(a)} cases): within all targets {100 * a[:, 3].mean():.1f} %, "
          f"largest errors: scale {a[:, 0].max():.3f} %, roll {a[:, 1].max():.4f} deg, edges {a[:, 2].max():.2f} px")


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _d1(rows: list[dict], key: str) -> float:
    n = sum(r[key]["n"] for r in rows)
    return 100 * sum(r[key]["wrong"] for r in rows) / n if n else math.nan


def report(rows: list[dict], d1: bool) -> dict:
    out: dict = {}
    pert = [r for r in rows if r["case"] > 0]
    flat = [r for r in rows if r["case"] == 0]
    print(f"\n## Estimation on {len(pert)} perturbed cases ({len({r['scene'] for r in pert})} scenes)")
    print("| subset | cases | refused | within all targets (planted) | scale | roll | top/bottom | "
          "within all targets (own rig) |")
    print("|---|---|---|---|---|---|---|---|")
    groups = {"all": pert}
    for kind in sorted({r["kind"] for r in pert}):
        groups[kind] = [r for r in pert if r["kind"] == kind]
    for name, rs in groups.items():
        ok = [r for r in rs if r["reliable"]]
        n = len(rs)
        if not n:
            continue
        f = {k: sum(1 for r in ok if cond(r["err"])) / n for k, cond in (
            ("all", lambda e: _within(e)),
            ("scale", lambda e: abs(e["scale"]) <= TARGETS["scale"]),
            ("roll", lambda e: abs(e["rotation_deg"]) <= TARGETS["rotation_deg"]),
            ("edges", lambda e: max(abs(e["top_px"]), abs(e["bottom_px"])) <= TARGETS["edge_px"]))}
        own = sum(1 for r in ok if r["ok_own"]) / n
        print(f"| {name} | {n} | {n - len(ok)} | {_pct(f['all'])} | {_pct(f['scale'])} | {_pct(f['roll'])} | "
              f"{_pct(f['edges'])} | {_pct(own)} |")
        out[f"estimation/{name}"] = {"cases": n, "refused": n - len(ok), **{k: v for k, v in f.items()}, "own": own}
    errs = np.array([[abs(r["err"]["scale"]) * 100, abs(r["err"]["rotation_deg"]),
                      max(abs(r["err"]["top_px"]), abs(r["err"]["bottom_px"]))] for r in pert if r["reliable"]])
    if len(errs):
        p95 = np.percentile(errs, 95, axis=0)
        print(f"\n95th percentile errors (planted): scale {p95[0]:.3f} %, roll {p95[1]:.4f} deg, edges {p95[2]:.2f} px")
        out["p95"] = {"scale_pct": p95[0], "rotation_deg": p95[1], "edge_px": p95[2]}
    refused_flat = [r for r in flat if not r["reliable"]]
    print(f"unperturbed pairs refused: {len(refused_flat)} of {len(flat)}"
          + "".join(f"\n  - {r['scene']}: {r['reason']}" for r in refused_flat))
    for r in pert:
        if not r["reliable"]:
            print(f"  refused {r['scene']} case {r['case']}: {r['reason']}")
    out["unperturbed_refused"] = len(refused_flat)
    print("models chosen: " + ", ".join(f"{m} {sum(1 for r in rows if r['model'] == m)}" for m in ("similarity", "homography"))
          + "; horizontal offset from: " + ", ".join(f"{x} {sum(1 for r in rows if r['x_source'] == x)}"
                                                     for x in ("nominal", "client", "scene")))
    mirror = [r["mirror"] for r in flat if "mirror" in r and abs(r["mirror"]["rotation_deg"][0]) > 0.01
              and abs(r["mirror"]["scale"][0]) > 0.0005]
    if mirror:
        keep_roll = sum(1 for m in mirror if m["rotation_deg"][0] * m["rotation_deg"][1] > 0)
        flip_scale = sum(1 for m in mirror if m["scale"][0] * m["scale"][1] < 0)
        print(f"mirror test on the {len(mirror)} unperturbed pairs whose own rows are off by > 0.05 % and > 0.01 deg: "
              f"roll keeps its sign in {keep_roll}, scale flips in {flip_scale} (the pair's own misalignment: "
              "both; one the estimator invented: neither)")
        out["mirror"] = {"pairs": len(mirror), "roll_kept": keep_roll, "scale_flipped": flip_scale}
    if d1:
        answered = [r for r in pert if r["d1_auto"] is not None]
        print(f"\n## D1-all % of the default mode ({len(answered)} of {len(pert)} perturbed cases answered by rig=auto)")
        print("| subset | centred (today's default) | true rig | rig=auto |")
        print("|---|---|---|---|")
        for name in groups:
            rs = [r for r in answered if name == "all" or r["kind"] == name]
            if rs:
                vals = [_d1(rs, k) for k in ("d1_centred", "d1_true", "d1_auto")]
                print(f"| {name} | {vals[0]:.2f} | {vals[1]:.2f} | {vals[2]:.2f} |")
                out[f"d1/{name}"] = dict(zip(("centred", "true", "auto"), vals))
        fa = [r for r in flat if r["d1_auto"] is not None]
        print(f"\nUnperturbed pairs ({len(fa)} of {len(flat)} answered by rig=auto): D1-all centred "
              f"{_d1(fa, 'd1_centred'):.2f} %, rig=auto {_d1(fa, 'd1_auto'):.2f} %")
        out["d1/unperturbed"] = {"centred": _d1(fa, "d1_centred"), "auto": _d1(fa, "d1_auto"), "cases": len(fa)}
        kitti = [r for r in rows if r["kind"] == "kitti" and r["d1_auto"] is not None and "auto_ms" in r]
        if kitti:
            est_ms = statistics.median(r["auto_ms"] for r in kitti)
            pipe_ms = statistics.median(r["d1_auto"]["ms"] for r in kitti)
            print(f"\nTime on {len(kitti)} KITTI-size (~1242x375) cases: rig=auto (estimate + rectify) median "
                  f"{est_ms:.1f} ms, pipeline median {pipe_ms:.0f} ms: {100 * est_ms / pipe_ms:.1f} % of it")
            out["time"] = {"auto_ms": est_ms, "pipeline_ms": pipe_ms, "ratio": est_ms / pipe_ms}
    else:
        kitti = [r for r in rows if r["kind"] == "kitti"]
        if kitti:
            print(f"\nEstimation time on KITTI-size pairs: median {statistics.median(r['auto_ms'] for r in kitti):.1f} ms")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(REPO.parent / "shared" / "realstereo"), help="the realstereo folder")
    ap.add_argument("--split", default="val", choices=["train", "val"])
    ap.add_argument("--no-motorcycle", action="store_true")
    ap.add_argument("--per-scene", type=int, default=4, help="perturbed cases per scene")
    ap.add_argument("--max-scenes", type=int, default=0, help="the first N scenes only (0 = all)")
    ap.add_argument("--stride", type=int, default=1, help="every k-th scene only (a quick spread-out subset)")
    ap.add_argument("--no-d1", dest="d1", action="store_false", help="estimation only, no pipeline runs")
    ap.add_argument("--store", default=str(REPO / "model_store"))
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (one thread each)")
    ap.add_argument("--json", help="also write every case here")
    ap.add_argument("--rendered", type=int, default=0,
                    help="also N rendered street and N indoor scenes with exact rectification (estimation only)")
    ap.add_argument("--estimator", default="{}",
                    help='RigEstimationConfig overrides as JSON, e.g. \'{"min_inliers": 40}\' (tuning, train split)')
    args = ap.parse_args(argv)

    from app.training.realstereo import split_scenes

    scenes = []
    if Path(args.root).exists():
        scenes = [s.name for s in split_scenes(args.root, args.split, ("kitti", "middlebury"))]
    else:
        print(f"# {args.root} not found: Motorcycle only")
    scenes = scenes[::max(1, args.stride)]
    if args.max_scenes:
        scenes = scenes[:args.max_scenes]
    if not args.no_motorcycle:
        scenes.append("motorcycle")
    print(f"# rig bench: {args.split} split of {args.root} ({len(scenes)} scenes incl. Motorcycle: "
          f"{not args.no_motorcycle}), {args.per_scene} perturbations each, D1: {args.d1}, {args.jobs} job(s), "
          f"load average {os.getloadavg()[0]:.1f} at start")
    jobs = [{"root": args.root, "scene": s, "per_scene": args.per_scene, "d1": args.d1, "store": args.store,
             "estimator": json.loads(args.estimator)} for s in scenes]
    t0 = time.perf_counter()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as ex:
            rows = [r for rs in ex.map(run_scene, jobs) for r in rs]
    else:
        rows = [r for j in jobs for r in run_scene(j)]
    summary = report(rows, args.d1)
    if args.rendered:
        rendered_check(args.rendered, args.per_scene)
    print(f"\n# {time.perf_counter() - t0:.0f} s, load average {os.getloadavg()[0]:.1f} at the end")
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "cases": rows}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
