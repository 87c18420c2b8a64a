"""Engine benchmark: median seconds per pair and peak memory of every fusion mode at 1242x375.

    python benchmarks/engine_bench.py                 # shipped model_store, lite, plus paper and SGBM
    python benchmarks/engine_bench.py --runs 3 --modes sm,prop,full
    python benchmarks/engine_bench.py --no-paper --modes rgbd,full --backends torch,onnxruntime   # docs/onnx.md

For each configuration a fresh process loads the pipeline, runs one warm-up and ``--runs`` timed pairs
(a rendered street scene from the synthetic test split), and reports the median wall time and the
process's peak resident memory. Rows:

* ``sgbm``: OpenCV StereoSGBM at tele resolution alone (the classical stereo source), and
  ``sgbm, FOV only``: the same without the band right of the tele FOV (``SgbmConfig.match_right_band``);
* every mode with ``stereo=classical`` and ``stereo=learned`` that the shipped store can run (lite);
* the same modes with the ``paper`` profiles, built with random weights for timing only (never served),
  at their native resolution (work_width 0, maxdisp 192), to show what the faithful networks cost here;
* each network alone (``net:<name>``), as the pipeline calls its predictor (resize, pad, forward, unpad,
  resize back), on the inputs the ``full`` mode with stereo=classical gives it (MT-TW-SMNet: the SM branch
  alone and both branches).

``--backends`` runs every lite row with each backend (``torch``; ``onnxruntime``: the ONNX graphs in ONNX
Runtime, exported into ``--onnx-cache`` in a separate process first, so no row's time or memory includes
the export). The paper rows stay torch.

The targets (issue: trained models): ``full`` <= 1.5 s and ``sm`` <= 0.8 s median with the lite models.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HW = (375, 1242)


def _pair():
    from app.synth import make_sample, split_seeds

    return make_sample(split_seeds("test", 1)[0], "street", hw=HW)


def _paper_store(tmp: Path) -> Path:
    """A store of the paper profiles with random weights: for timing only, never served."""
    import torch

    from app.inference.model_store import Preprocessing, save_model
    from app.nets.registry import NETWORKS, build_network, network_config

    torch.manual_seed(0)
    for name in NETWORKS:
        cfg = network_config(name, "paper").to_dict()
        if name == "rgbd-shg-sidenet":
            cfg.update(sparse_channel=True, validity_channel=True)
        save_model(tmp, name, "0.0.0-timing", build_network(name, cfg), name, "paper", cfg,
                   Preprocessing(work_width=0, maxdisp=int(cfg["maxdisp"]), input_multiple=int(cfg["input_multiple"])),
                   notes="random weights, timing only")
    return tmp


NETS = ("mt-tw-smnet", "mt-tw-smnet+side", "rgbd-shg-sidenet", "shg-fusion")


def _net_call(pipe, s, net: str):
    """The predictor call of one network on the inputs the full mode (stereo=classical) gives it."""
    from app.fusion.sparse import sample_sparse
    from app.inference.pipeline import PipelineRequest, _Run

    run = _Run(pipe, PipelineRequest(s.wide, s.tele, s.rig, "full", "classical"))
    if net.startswith("mt-tw-smnet"):
        pred = pipe.registry.get("mt-tw-smnet")
        return lambda: pred.stereo_and_side(s.wide, s.tele, s.rig, run_sm=True, run_side=net.endswith("+side"))
    if net == "rgbd-shg-sidenet":
        pred = pipe.registry.get(net)
        sparse, valid = sample_sparse(run.centre.disparity, s.rig)
        prior = run.completion_for(pred).disparity
        return lambda: pred.side_net(s.wide, sparse, valid, prior)
    pred = pipe.registry.get(net)
    a, b = run.rgbd.disparity, run.completion_for(pred).disparity
    return lambda: pred.fuse(a, b, s.wide)


def run_one(spec: dict) -> dict:
    """Runs in a child process: time one configuration."""
    import cv2
    import torch

    torch.set_num_threads(spec["threads"])
    cv2.setNumThreads(spec["threads"])
    from app.fusion.classical_stereo import SgbmConfig, classical_stereo
    from app.inference.pipeline import Pipeline, PipelineRequest
    from app.inference.registry import ModelRegistry

    backend = spec.get("backend", "torch")
    if spec["mode"] == "export":  # warms the ONNX cache; timed rows then only load the files
        ModelRegistry.load(spec["store"], backend="onnxruntime", onnx_cache=spec["onnx_cache"])
        return spec
    s = _pair()
    if spec["mode"] == "sgbm":
        config = SgbmConfig(match_right_band=spec.get("band", True))
        fn = lambda: classical_stereo(s.wide, s.tele, s.rig, config)
    elif spec["mode"].startswith("net:"):
        pipe = Pipeline(ModelRegistry.load(spec["store"], backend=backend, onnx_cache=spec.get("onnx_cache")))
        fn = _net_call(pipe, s, spec["mode"][4:])
    else:
        pipe = Pipeline(ModelRegistry.load(spec["store"], backend=backend, onnx_cache=spec.get("onnx_cache")))
        ok, reason = pipe.availability(spec["mode"], spec["stereo"])
        if not ok:
            return {**spec, "skipped": reason}
        req = PipelineRequest(s.wide, s.tele, s.rig, spec["mode"], spec["stereo"])
        fn = lambda: pipe.run(req)
    fn()
    times = []
    for _ in range(spec["runs"]):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {**spec, "median_s": statistics.median(times), "min_s": min(times), "peak_mib": peak_mib}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--store", default=str(REPO / "model_store"))
    ap.add_argument("--modes", default="sm,side,ds,ds_fgs,prop,rgbd,rgbd_ds,shg,full")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-paper", action="store_true", help="skip the paper-profile rows")
    ap.add_argument("--backends", default="torch", help="comma-separated: torch, onnxruntime")
    ap.add_argument("--nets", default=",".join(NETS), help="network-alone rows ('' for none)")
    ap.add_argument("--no-sgbm", action="store_true", help="skip the SGBM-alone row")
    ap.add_argument("--onnx-cache", default=None, help="the ONNX cache (default: the service's, TW_ONNX_CACHE)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(run_one(json.loads(args.child))))
        return 0

    from app.settings import Settings

    backends = args.backends.split(",")
    cache = args.onnx_cache or str(Settings().onnx_cache)
    sgbm = {"mode": "sgbm", "stereo": "classical", "store": args.store, "backend": "-"}
    specs = [] if args.no_sgbm else [{"label": "sgbm", **sgbm}, {"label": "sgbm, FOV only", "band": False, **sgbm}]
    # each row with every backend back to back, so that a change of the machine's load between rows does
    # not fall on one backend only
    lite = {"label": "lite", "store": args.store, "onnx_cache": cache}
    rows = [{"mode": m, "stereo": stereo} for stereo in ("classical", "learned") for m in args.modes.split(",") if m]
    rows += [{"mode": f"net:{n}", "stereo": "-"} for n in args.nets.split(",") if n]
    specs += [{**lite, **row, "backend": backend} for row in rows for backend in backends]
    tmp = None
    if not args.no_paper:
        tmp = tempfile.TemporaryDirectory()
        store = str(_paper_store(Path(tmp.name)))
        specs += [{"label": "paper (random weights)", "mode": m, "stereo": "learned", "store": store,
                   "backend": "torch"} for m in ("sm", "full")]
    if "onnxruntime" in backends:
        t0 = time.perf_counter()
        warm = {"mode": "export", "store": args.store, "onnx_cache": cache, "threads": args.threads, "runs": 0}
        subprocess.run([sys.executable, __file__, "--child", json.dumps(warm)], check=True, capture_output=True,
                       cwd=REPO)
        print(f"# ONNX graphs ready in {cache} ({time.perf_counter() - t0:.0f} s: export or cache check)")
    print(f"# {HW[1]}x{HW[0]}, {args.threads} threads, median of {args.runs} after a warm-up, "
          f"load average {os.getloadavg()[0]:.1f} at start")
    print("| profile | mode | stereo | backend | median s | min s | peak MiB | load avg |")
    print("|---|---|---|---|---|---|---|---|")
    for spec in specs:
        spec = {**spec, "runs": args.runs, "threads": args.threads}
        out = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], check=False, capture_output=True,
                             text=True, cwd=REPO)
        if out.returncode != 0:
            print(f"| {spec['label']} | {spec['mode']} | {spec['stereo']} | {spec['backend']} | failed: "
                  f"{out.stderr.strip()[-200:]} |")
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        if "skipped" in r:
            continue
        print(f"| {r['label']} | {r['mode']} | {r['stereo']} | {r['backend']} | {r['median_s']:.3f} | {r['min_s']:.3f} "
              f"| {r['peak_mib']:.0f} | {os.getloadavg()[0]:.1f} |", flush=True)
    if tmp:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
