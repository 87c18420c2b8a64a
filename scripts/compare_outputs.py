"""Behaviour check for refactors: every fusion mode's output on a few real frames, saved, then compared.

    python -m scripts.compare_outputs save DIR [--root ../shared/realstereo] [--store model_store]
    python -m scripts.compare_outputs compare BEFORE AFTER

Run it with ``python -m`` from the checkout to be measured: the current folder then comes first on
``sys.path``, so its ``app`` is the one imported (the script prints which). ``save`` runs every mode of
``FUSION_MODES`` with both stereo sources where the model store allows it, and each classical completion
method on SGBM's centre, on two KITTI 2012 frames, one Middlebury scene, one ETH3D scene and Motorcycle,
and writes one ``.npz`` per frame. ``compare`` prints the largest absolute difference of every array and
whether it is bit-identical (NaN where NaN); it exits 1 when any array differs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

FRAMES = ("kitti2012_000004", "kitti2012_000010", "middeval3Q_Adirondack", "eth3d_delivery_area_1l")
COMPLETION_METHODS = ("row", "planes", "geodesic", "fgs")


def _samples(root: Path):
    from app.training.datasets import motorcycle_sample
    from app.training.realstereo import read_real_scene, read_scene_table

    scenes = {s.name: s for s in read_scene_table(root)}
    for name in FRAMES:
        yield read_real_scene(root, scenes[name])
    yield motorcycle_sample()


def _outputs(pipeline, sample) -> dict[str, np.ndarray]:
    from app.fusion import CompletionConfig, classical_stereo, complete_surround
    from app.fusion.classical_stereo import stereo_region
    from app.inference.modes import FUSION_MODES, StereoSource
    from app.inference.pipeline import PipelineRequest

    out: dict[str, np.ndarray] = {}
    for mode in FUSION_MODES:
        for stereo in StereoSource:
            if not pipeline.availability(mode, stereo)[0]:
                continue
            r = pipeline.run(PipelineRequest(sample.wide, sample.tele, sample.rig, mode, stereo))
            out[f"{mode}.{stereo.value}.disparity"] = r.disparity
            out[f"{mode}.{stereo.value}.confidence"] = r.confidence
    d, c = classical_stereo(sample.wide, sample.tele, sample.rig, pipeline.classical)
    inside = stereo_region(pipeline.classical, sample.rig)
    d, c = np.where(inside, d, np.nan).astype(np.float32), np.where(inside, c, 0).astype(np.float32)
    for method in COMPLETION_METHODS:
        for holes in ("row", "background", "method"):
            cfg = CompletionConfig(method=method, centre_holes=holes)
            disp, conf = complete_surround(sample.wide, d, c, sample.rig, cfg)
            out[f"completion-{method}-{holes}.disparity"] = disp
            out[f"completion-{method}-{holes}.confidence"] = conf
    return out


def save(folder: Path, root: Path, store: Path) -> None:
    import torch

    import app
    from app.inference.pipeline import Pipeline
    from app.inference.registry import ModelRegistry

    torch.set_num_threads(1)  # one order of reductions, whatever the machine's load
    print(f"app imported from {Path(app.__file__).parent}")
    folder.mkdir(parents=True, exist_ok=True)
    pipeline = Pipeline(ModelRegistry.load(store))
    for sample in _samples(root):
        arrays = _outputs(pipeline, sample)
        np.savez_compressed(folder / f"{sample.name}.npz", **arrays)
        print(f"{sample.name}: {len(arrays)} arrays")


def compare(before: Path, after: Path) -> int:
    files = sorted(p.name for p in before.glob("*.npz"))
    if not files or files != sorted(p.name for p in after.glob("*.npz")):
        print(f"the frames differ: {files} against {sorted(p.name for p in after.glob('*.npz'))}")
        return 1
    n, differ = 0, 0
    for name in files:
        a, b = np.load(before / name), np.load(after / name)
        if sorted(a.files) != sorted(b.files):
            print(f"{name}: the arrays differ: {sorted(set(a.files) ^ set(b.files))}")
            differ += 1
            continue
        worst = 0.0
        for key in sorted(a.files):
            x, y = a[key], b[key]
            n += 1
            same = x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
            if x.shape == y.shape:
                both = np.isfinite(x) & np.isfinite(y)
                diff = float(np.abs(x[both].astype(np.float64) - y[both]).max()) if both.any() else 0.0
                nan_same = bool(np.array_equal(np.isfinite(x), np.isfinite(y)))
            else:
                diff, nan_same = float("inf"), False
            worst = max(worst, diff)
            if not same:
                differ += 1
                print(f"  {name} {key}: max abs diff {diff:.3g}, NaN pattern same: {nan_same}")
        print(f"{name}: {len(a.files)} arrays, max abs diff {worst:.3g}")
    print(f"{n} arrays, {n - differ} bit-identical, {differ} differ: "
          f"{'bit-identical' if differ == 0 else 'NOT bit-identical'}")
    return 0 if differ == 0 else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scripts.compare_outputs", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("save")
    p.add_argument("folder", type=Path)
    p.add_argument("--root", type=Path, default=Path("../shared/realstereo"))
    p.add_argument("--store", type=Path, default=Path("model_store"))
    p = sub.add_parser("compare")
    p.add_argument("before", type=Path)
    p.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.command == "save":
        save(args.folder, args.root, args.store)
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
