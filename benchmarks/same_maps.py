"""Are two checkouts' answers the same? Every map, bit for bit, on the real validation split.

    python benchmarks/same_maps.py --base /path/to/other/checkout            # against this one
    python benchmarks/same_maps.py --base OLD --head NEW --modes full,prop,auto,rgbd_ds

Each checkout runs in a process of its own (its ``app`` first on the path, its own ``model_store``):
``Pipeline.run_modes`` with classical stereo on every scene of the split at its own size, and writes the
disparity and confidence of each mode to an .npz. The two files are then compared with NaN equal to NaN.
A speed-up that claims to change nothing is checked with this; it also times ``full`` per checkout.
Where maps differ (a change that only rounds differently, as folding the batch norms) it prints the
largest difference and each mode's D1-all pooled over the split, for both checkouts.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

_RUN = """
import sys, time
sys.path.insert(0, {repo!r})
import numpy as np
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.training.realstereo import read_real_scene, split_scenes
pipeline = Pipeline(ModelRegistry.load({repo!r} + "/model_store"))
out, spent = {{}}, 0.0
for scene in split_scenes({root!r}, {split!r}, ("kitti", "middlebury")):
    s = read_real_scene({root!r}, scene)
    out[scene.name + "/gt"] = s.disparity
    request = PipelineRequest(s.wide, s.tele, s.rig, "full", "classical")
    for mode, r in pipeline.run_modes(request, {modes!r}).items():
        out[scene.name + "/" + mode] = r.disparity
        out[scene.name + "/" + mode + "/confidence"] = r.confidence
    t0 = time.perf_counter()
    pipeline.run(request)
    spent += time.perf_counter() - t0
np.savez_compressed({out!r}, **out)
print(f"{{len(out) // (2 * len({modes!r}) + 1)}} scenes; full: {{spent:.2f}} s in all")
"""


def _pooled_d1(maps: dict[str, np.ndarray], gts: dict[str, np.ndarray], mode: str) -> float:
    """D1-all (%) of one mode's disparities over every scene's labelled pixels, pooled."""
    wrong = total = 0
    for scene, gt in gts.items():
        valid = np.isfinite(gt) & (gt > 0)
        err = np.abs(np.nan_to_num(maps[f"{scene}/{mode}"], nan=0.0) - gt)[valid]
        wrong += int(((err > 3) & (err > 0.05 * gt[valid])).sum())
        total += int(valid.sum())
    return 100.0 * wrong / max(total, 1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", type=Path, required=True, help="a checkout (its app/ and model_store/)")
    ap.add_argument("--head", type=Path, default=REPO)
    ap.add_argument("--root", type=Path, default=REPO.parent / "shared" / "realstereo")
    ap.add_argument("--split", default="val")
    ap.add_argument("--modes", default="full,prop,auto,rgbd_ds")
    args = ap.parse_args(argv)
    modes = args.modes.split(",")
    maps = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, repo in (("base", args.base), ("head", args.head)):
            out = str(Path(tmp) / f"{name}.npz")
            code = _RUN.format(repo=str(repo.resolve()), root=str(args.root), split=args.split, modes=modes, out=out)
            r = subprocess.run([sys.executable, "-c", code], cwd=tmp, capture_output=True, text=True)
            if r.returncode:
                raise SystemExit(f"{repo}: {r.stderr[-2000:]}")
            print(f"{name} ({repo}): {r.stdout.strip()}")
            with np.load(out) as f:
                maps[name] = {k: f[k] for k in f.files}
    base, head = maps["base"], maps["head"]
    gts = {k.rsplit("/", 1)[0]: base.pop(k) for k in list(base) if k.endswith("/gt")}
    for k in [k for k in head if k.endswith("/gt")]:
        head.pop(k)
    differ = [k for k in base if k not in head or not np.array_equal(base[k], head[k], equal_nan=True)]
    print(f"{len(base)} maps ({', '.join(modes)}: disparity and confidence); differing: {len(differ)}"
          + (f", e.g. {differ[:5]}" if differ else ""))
    if differ and set(head) == set(base):
        largest = max(float(np.nanmax(np.abs(base[k] - head[k]), initial=0.0)) for k in differ)
        print(f"largest difference in a differing map: {largest:.3g}")
        for mode in modes:
            print(f"  {mode}: D1-all {_pooled_d1(base, gts, mode):.3f} % (base) -> "
                  f"{_pooled_d1(head, gts, mode):.3f} % (head)")
    return 1 if differ or set(head) != set(base) else 0


if __name__ == "__main__":
    raise SystemExit(main())
