"""How stable is ``auto``'s street test? Per real scene, the ground plane's horizon under other RANSAC seeds
and another search range.

    python benchmarks/street_test_stability.py --root ../shared/realstereo
    python benchmarks/street_test_stability.py --seeds 5 --json street_stability.json

``auto`` calls a scene a street when the robust plane through the tele FOV's bottom rows
(:func:`centre_ground`, RANSAC with a fixed seed) has its horizon inside ``StreetConfig.horizon`` of the
image height (:func:`horizon_fraction`). That plane is a draw: this fits it with ``--seeds`` seeds, on the
SGBM map of the pipeline's tuned range (104 px) and of the range a reduced working grid of the pair's size
would search (:meth:`SgbmConfig.on_work_grid`), and lists every scene whose decision is not the same under
all of them, with its horizons. Nothing is tuned here; Motorcycle is not among the scenes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))


def main(argv: list[str] | None = None) -> int:
    import cv2
    import torch

    from app.fusion.classical_stereo import classical_stereo
    from app.fusion.completion.street import centre_ground, horizon_fraction
    from app.inference.pipeline import Pipeline
    from app.inference.registry import ModelRegistry
    from app.training.realstereo import read_real_scene, read_scene_table

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=REPO.parent / "shared" / "realstereo")
    ap.add_argument("--store", type=Path, default=REPO / "model_store")
    ap.add_argument("--seeds", type=int, default=5, help="RANSAC seeds from the pipeline's own (1000) on")
    ap.add_argument("--json", type=Path, default=None, help="write every scene's horizons here")
    args = ap.parse_args(argv)

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    pipeline = Pipeline(ModelRegistry.load(args.store))
    planes = pipeline.surround.planes
    lo, hi = planes.street.horizon
    rows, unstable = [], {}
    for scene in read_scene_table(args.root):
        if scene.name.startswith("SYNTH"):
            continue
        s = read_real_scene(args.root, scene)
        row = {"scene": scene.name, "kind": scene.kind}
        on_grid = pipeline.classical.on_work_grid(s.rig.wide_hw)
        row["range_px"] = round(on_grid.max_disparity_wide_px, 1)
        for tag, sgbm in (("tuned_range", pipeline.classical), ("grid_range", on_grid)):
            d, c = classical_stereo(s.wide, s.tele, s.rig, sgbm)
            grounds = [centre_ground(d, c, s.rig, planes, seed=1000 + k) for k in range(args.seeds)]
            row[tag] = [None if g is None else round(horizon_fraction(g, s.rig), 3) for g in grounds]
        calls = {h is not None and lo <= h <= hi for h in row["tuned_range"] + row["grid_range"]}
        rows.append(row)
        if len(calls) > 1:
            unstable.setdefault(scene.kind, []).append(row)
            print(f"{scene.name:32s} {scene.kind:10s} horizons, 104 px: {row['tuned_range']}; "
                  f"{row['range_px']} px: {row['grid_range']}", flush=True)
    print(f"\nstreet = horizon in [{lo}, {hi}] of the height; {args.seeds} seeds x 2 ranges per scene")
    for kind in sorted({r["kind"] for r in rows}):
        n = sum(r["kind"] == kind for r in rows)
        print(f"  {kind:10s} {len(unstable.get(kind, [])):3d} of {n:3d} scenes change their call")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
