"""Diagnostic (docs/tuning.md, round 6, "tried and dropped"): can each image choose its own completion
method by how well the method, run from the middle of the tele FOV, predicts SGBM's values in the outer ring?

    python scripts/ring_selection_check.py [--ring 0.2] [--split train] [--root ../shared/realstereo]

Prints, per kind of scene, the pooled D1-all of each candidate alone and of the per-image choice. The
candidates and SGBM settings are written out (the round-6 winners before the centre-hole fill), so the
figures in docs/tuning.md reproduce whatever today's defaults are.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from app.evaluation import MetricAccumulator
from app.evaluation.metrics import pixel_errors
from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.completion import CompletionConfig, GeodesicConfig, PlaneConfig, complete_surround
from app.fusion.tune_real import realstereo_pairs
from app.geometry import TeleWideRig

SGBM = SgbmConfig(max_disparity_wide_px=104.0, block_size=7, p2_per_px=96, uniqueness_ratio=5, speckle_window=0,
                  lr_max_diff_px=1.0, photometric="hist")
PLANES = PlaneConfig(n_bands=8, inlier_px=2.5, ground_rows=0.25, vertical="constant", behind_penalty=1.0)
CANDIDATES = {
    "geodesic25": CompletionConfig(method="geodesic", centre_holes="method", planes=PLANES,
                                   geodesic=GeodesicConfig(sigma_color=5.0, cutoff_px=25.0)),
    "row": CompletionConfig(method="row", centre_holes="method", planes=PLANES),
    "geodesic100": CompletionConfig(method="geodesic", centre_holes="method", planes=PLANES,
                                    geodesic=GeodesicConfig(sigma_color=5.0, cutoff_px=100.0)),
    "planes": CompletionConfig(method="planes", centre_holes="method", planes=PLANES),
}
_PAIRS: list = []  # forked into the pool


def score_pair(args: tuple[int, float]) -> tuple[str, dict[str, tuple[float, MetricAccumulator]]]:
    """(kind, candidate -> (ring error share, metrics against the ground truth)) of one pair."""
    i, ring = args
    p = _PAIRS[i]
    d, c = classical_stereo(p.wide, p.tele, p.rig, SGBM)
    x0, y0, x1, y1 = p.rig.tele_rect
    w, h = x1 - x0, y1 - y0
    ix0, ix1, iy0, iy1 = x0 + round(ring * w), x1 - round(ring * w), y0 + round(ring * h), y1 - round(ring * h)
    inner = TeleWideRig.from_rect(p.rig.wide_hw, (ix0, iy0, ix1, iy1), (iy1 - iy0, ix1 - ix0))
    outer_ring = p.rig.tele_mask() & ~inner.tele_mask() & np.isfinite(d)
    out = {}
    for name, cfg in CANDIDATES.items():
        full, _ = complete_surround(p.wide, d, c, p.rig, cfg)
        from_middle, _ = complete_surround(p.wide, np.where(inner.tele_mask(), d, np.nan).astype(np.float32),
                                           np.where(inner.tele_mask(), c, 0), inner, cfg)
        _, wrong = pixel_errors(from_middle, d)
        acc = MetricAccumulator()
        acc.add(full, p.disparity, p.rig)
        out[name] = (float(wrong[outer_ring].mean()) if outer_ring.any() else 1.0, acc)
    return p.name.split("/")[0], out


def main() -> None:
    global _PAIRS
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ring", type=float, default=0.2, help="ring width as a fraction of the FOV's size")
    parser.add_argument("--split", default="train")
    parser.add_argument("--root", default="../shared/realstereo")
    args = parser.parse_args()
    _PAIRS = realstereo_pairs(args.root, args.split)
    with ProcessPoolExecutor(2) as ex:
        results = list(ex.map(score_pair, [(i, args.ring) for i in range(len(_PAIRS))]))
    for kind in ("kitti", "middlebury"):
        mine = [o for k, o in results if k == kind]
        cells = []
        for choice in [[n] for n in CANDIDATES] + [["geodesic25", "row"], list(CANDIDATES)]:
            acc = MetricAccumulator()
            for o in mine:
                acc.merge(o[min(choice, key=lambda n: o[n][0])][1])
            cells.append(f"{'+'.join(choice)} {acc.result()['d1_all']:.2f}")
        print(f"{kind} ({len(mine)} pairs): " + " | ".join(cells))


if __name__ == "__main__":
    main()
