"""Parameter search for the classical pipeline (SGBM centre + surround completion) on the real train split
of ``../shared/realstereo`` (KITTI 2012 street frames and Middlebury rooms), by D1.

    python -m app tune real --root ../shared/realstereo            # the staged search on split "train"
    python -m app tune real --root ../shared/realstereo --measure  # today's defaults on split "val"
                                                                   # (--split train: on the train split)
    python -m app tune real --root ../shared/realstereo --street   # rounds 8-9: street sides and the
                                                                   # holes' fill, from today's defaults

The objective is the mean of the per-kind D1-all (KITTI's pooled pixels outnumber Middlebury's seven to
one, so a pooled D1 would tune for streets alone). The search is staged, as the synthetic one
(:mod:`app.fusion.tune`): SGBM first, scored through the planes completion; then the background and
ground planes; then the geodesic and FGS fills on top of the chosen planes; then which of the four
methods the ``prop`` mode uses. The validation split is only measured, never searched on.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from app.evaluation import MetricAccumulator
from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.completion import (
    CompletionConfig,
    FgsFillConfig,
    GeodesicConfig,
    PlaneConfig,
    StreetConfig,
    complete_surround,
)
from app.fusion.tune import Pair, best_of, grid, max_disparity

REAL_KINDS = ("kitti", "middlebury")

SGBM_GRID = {"block_size": (5, 7, 9), "p2_per_px": (96, 160, 256), "uniqueness_ratio": (5, 10)}
SGBM_GRID_2 = {"speckle_window": (0, 100), "lr_max_diff_px": (1.0, 2.0), "photometric": ("meanstd", "hist")}
PLANE_GRID = {"n_bands": (3, 4, 8), "inlier_px": (1.0, 1.5, 2.5), "quantile": (1.0,),
              "ground_rows": (0.0, 0.25, 0.4)}
PLANE_GRID_2 = {"vertical": ("plane", "constant"), "ground_slope_x": (True, False), "behind_penalty": (0.0, 1.0)}
GEODESIC_GRID = {"sigma_color": (5.0, 10.0, 20.0), "cutoff_px": (25.0, 50.0, 100.0, 200.0)}
FGS_GRID = {"lam": (100.0, 1000.0), "sigma_color": (2.0, 8.0)}
# Last stage: closing the tele FOV's holes by row before the method's fill changes what the geodesic fill
# has left to do (only the seam), so its cut-off is searched again with it.
HOLES_GRID = {"centre_holes": ("method", "row"), "cutoff_px": (6.0, 9.0, 12.0, 16.0, 25.0)}
# Round 8 (tune_street): a street's sides and upright objects (StreetConfig), then the holes' fill again.
STREET_GRID = {"enabled": (False, True), "down_to_ground": (False, True)}
STREET_GRID_2 = {"edge_matches": (4, 8, 16), "road_tol_px": (1.0, 3.0, 6.0)}
# Round 9: the strip inside the FOV that the tele does not see, and the rows' vote
STREET_GRID_3 = {"hidden_strip": (False, True), "smooth_rows": (0.0, 0.1, 0.2, 0.3)}
STREET_HOLES = ("row", "background")

# The search starts from the round-5 defaults (chosen on synthetic data; docs/tuning.md), written out so a
# rerun reproduces round 6 whatever today's defaults are.
START_SGBM = SgbmConfig(max_disparity_wide_px=184.0, block_size=9, p1_per_px=8, p2_per_px=160, uniqueness_ratio=10,
                        speckle_window=100, speckle_range=2, pre_filter_cap=31, lr_max_diff_px=2.0, pad=True,
                        photometric="meanstd", use_wls=False, match_right_band=False)
START_COMPLETION = CompletionConfig(
    method="geodesic", centre_holes="method",
    planes=PlaneConfig(n_bands=8, quantile=1.0, vertical="plane", inlier_px=1.0, ransac_iters=64, behind_penalty=0.0,
                       min_points=30, max_points=1000, ground_rows=0.0, ground_slope_x=True,
                       street=StreetConfig(enabled=False)),
    geodesic=GeodesicConfig(sigma_color=5.0, cutoff_px=400.0, scale=0.5, blur_px=1.0),
    fgs=FgsFillConfig(lam=1000.0, sigma_color=2.0, min_support=0.02), decay_px=50.0, plane_confidence=0.1)

# Worker state: the pairs are forked into the pool once, so each job sends only its settings.
_PAIRS: list[Pair] = []


def realstereo_pairs(root: str | Path, split: str, kinds: Sequence[str] = REAL_KINDS) -> list[Pair]:
    """The tele-wide pairs of one split of the real stereo folder, named ``kind/scene``."""
    from app.training.realstereo import iter_realstereo

    return [Pair(f"{s.meta['kind']}/{s.name}", s.wide, s.tele, s.disparity, s.rig)
            for s in iter_realstereo(root, split, tuple(kinds))]


def _score_pair(args: tuple[int, SgbmConfig, CompletionConfig]) -> tuple[str, MetricAccumulator]:
    i, sgbm, completion = args
    p = _PAIRS[i]
    d, c = classical_stereo(p.wide, p.tele, p.rig, sgbm)
    dense, _ = complete_surround(p.wide, d, c, p.rig, completion)
    acc = MetricAccumulator()
    acc.add(dense, p.disparity, p.rig)
    return p.name.split("/")[0], acc


class RealScorer:
    """Scores (SGBM, completion) settings on a list of pairs in a pool of forked worker processes."""

    def __init__(self, pairs: list[Pair], workers: int = 2) -> None:
        global _PAIRS
        _PAIRS = pairs
        self.pairs = pairs
        self.pool = ProcessPoolExecutor(workers) if workers > 1 else None

    def by_kind(self, sgbm: SgbmConfig, completion: CompletionConfig) -> dict[str, dict]:
        jobs = [(i, sgbm, completion) for i in range(len(self.pairs))]
        results = self.pool.map(_score_pair, jobs, chunksize=4) if self.pool else map(_score_pair, jobs)
        accs: dict[str, MetricAccumulator] = {}
        for kind, acc in results:
            accs.setdefault(kind, MetricAccumulator()).merge(acc)
        return {k: accs[k].result() for k in sorted(accs)}

    def objective(self, sgbm: SgbmConfig, completion: CompletionConfig) -> dict:
        """The per-kind metrics averaged over kinds (the search key), with each kind's D1-all beside them."""
        per = self.by_kind(sgbm, completion)
        out = {k: sum(r[k] for r in per.values()) / len(per) for k in ("d1_all", "d1_cen", "d1_sur", "epe_all")}
        out.update({f"d1_all_{kind}": r["d1_all"] for kind, r in per.items()})
        return out

    def close(self) -> None:
        if self.pool:
            self.pool.shutdown()


def _print_per_kind(label: str, result: dict) -> None:
    kinds = ", ".join(f"{k.removeprefix('d1_all_')} {v:.2f}" for k, v in result.items() if k.startswith("d1_all_"))
    print(f"\n{label}: mean D1-all {result['d1_all']:.2f} ({kinds})")


def tune_real(root: str | Path, workers: int = 2) -> tuple[SgbmConfig, CompletionConfig]:
    """The staged search on the train split; prints every stage's table and the winners."""
    t0 = time.perf_counter()
    pairs = realstereo_pairs(root, "train")
    sgbm = dataclasses.replace(START_SGBM, max_disparity_wide_px=max_disparity(pairs))
    print(f"{len(pairs)} train pairs ({', '.join(f'{k}: {sum(p.name.startswith(k) for p in pairs)}' for k in REAL_KINDS)}); "
          f"SGBM range {sgbm.max_disparity_wide_px} wide px")
    scorer = RealScorer(pairs, workers)
    completion = START_COMPLETION
    try:
        planes_only = dataclasses.replace(completion, method="planes")
        _print_per_kind("start (round-5 defaults, planes)", scorer.objective(sgbm, planes_only))
        sgbm, _ = best_of(grid(sgbm, SGBM_GRID), lambda c: scorer.objective(c, planes_only), "d1_all",
                          list(SGBM_GRID), "SGBM, stage 1 (planes completion)")
        sgbm, _ = best_of(grid(sgbm, SGBM_GRID_2), lambda c: scorer.objective(c, planes_only), "d1_all",
                          list(SGBM_GRID_2), "SGBM, stage 2 (planes completion)")

        def with_planes(p):
            return scorer.objective(sgbm, dataclasses.replace(completion, method="planes", planes=p))

        planes, _ = best_of(grid(completion.planes, PLANE_GRID), with_planes, "d1_all", list(PLANE_GRID),
                            "background and ground planes, stage 1")
        planes, _ = best_of(grid(planes, PLANE_GRID_2), with_planes, "d1_all", list(PLANE_GRID_2),
                            "background and ground planes, stage 2")
        completion = dataclasses.replace(completion, planes=planes)
        geodesic, _ = best_of(grid(completion.geodesic, GEODESIC_GRID), lambda g: scorer.objective(
            sgbm, dataclasses.replace(completion, method="geodesic", geodesic=g)), "d1_all", list(GEODESIC_GRID),
            "geodesic fill + planes")
        fgs, _ = best_of(grid(completion.fgs, FGS_GRID), lambda f: scorer.objective(
            sgbm, dataclasses.replace(completion, method="fgs", fgs=f)), "d1_all", list(FGS_GRID), "FGS fill + planes")
        completion = dataclasses.replace(completion, geodesic=geodesic, fgs=fgs)
        methods = [dataclasses.replace(completion, method=m) for m in ("row", "planes", "geodesic", "fgs")]
        completion, _ = best_of(methods, lambda c: scorer.objective(sgbm, c), "d1_all", ["method"],
                                "completion method")
        holes = [dataclasses.replace(completion, centre_holes=h, geodesic=dataclasses.replace(completion.geodesic,
                                                                                              cutoff_px=cut))
                 for h in HOLES_GRID["centre_holes"] for cut in HOLES_GRID["cutoff_px"]]
        completion, _ = best_of(holes, lambda c: scorer.objective(sgbm, c), "d1_all", ["centre_holes", "geodesic"],
                                "the tele FOV's holes closed by row (x geodesic cut-off 6, 9, 12, 16, 25 px)")
        _print_per_kind("winner", scorer.objective(sgbm, completion))
    finally:
        scorer.close()
    print(f"\nwinner SGBM: {sgbm}\nwinner completion: {completion}\ntotal {time.perf_counter() - t0:.0f} s")
    return sgbm, completion


def tune_street(root: str | Path, workers: int = 2) -> CompletionConfig:
    """Rounds 8 and 9 on the train split, from today's defaults: street sides on or off, with or without
    upright objects continued down to the ground; their edge and road settings; the strip of the FOV that
    the tele does not see and how many rows vote on each row's continuation (round 9); then how the tele
    FOV's holes are closed (the nearer or the farther row neighbour). Prints every stage's table and the
    winner."""
    t0 = time.perf_counter()
    pairs = realstereo_pairs(root, "train")
    scorer = RealScorer(pairs, workers)
    sgbm, completion = SgbmConfig(), CompletionConfig()
    try:
        def with_street(street: StreetConfig) -> dict:
            return scorer.objective(sgbm, dataclasses.replace(
                completion, planes=dataclasses.replace(completion.planes, street=street)))

        street, _ = best_of(grid(completion.planes.street, STREET_GRID), with_street, "d1_all", list(STREET_GRID),
                            "street sides")
        street, _ = best_of(grid(street, STREET_GRID_2), with_street, "d1_all", list(STREET_GRID_2),
                            "street sides: edge matches and road tolerance")
        street, _ = best_of(grid(street, STREET_GRID_3), with_street, "d1_all", list(STREET_GRID_3),
                            "street sides: the FOV's hidden strip and the rows' vote")
        completion = dataclasses.replace(completion, planes=dataclasses.replace(completion.planes, street=street))
        holes = [dataclasses.replace(completion, centre_holes=h) for h in STREET_HOLES]
        completion, _ = best_of(holes, lambda c: scorer.objective(sgbm, c), "d1_all", ["centre_holes"],
                                "the tele FOV's holes: nearer or farther row neighbour")
        _print_per_kind("winner", scorer.objective(sgbm, completion))
    finally:
        scorer.close()
    print(f"\nwinner completion: {completion}\ntotal {time.perf_counter() - t0:.0f} s")
    return completion


def measure_real(root: str | Path, split: str = "val", workers: int = 2) -> None:
    """Today's defaults with each completion method, per kind, on ``split``."""
    pairs = realstereo_pairs(root, split)
    scorer = RealScorer(pairs, workers)
    try:
        print(f"\n### real {split} split, {len(pairs)} pairs: D1-all % per kind\n")
        print("| completion | " + " | ".join(REAL_KINDS) + " | mean |\n|---|" + "---|" * (len(REAL_KINDS) + 1))
        fov_only = SgbmConfig(match_right_band=False)
        for label, sgbm, method in (("row", SgbmConfig(), "row"), ("planes", SgbmConfig(), "planes"),
                                    ("geodesic", SgbmConfig(), "geodesic"), ("fgs", SgbmConfig(), "fgs"),
                                    ("row, SGBM in the tele FOV only", fov_only, "row"),
                                    ("geodesic, SGBM in the tele FOV only", fov_only, "geodesic")):
            r = scorer.objective(sgbm, dataclasses.replace(CompletionConfig(), method=method))
            print(f"| {label} | " + " | ".join(f"{r[f'd1_all_{k}']:.2f}" for k in REAL_KINDS) + f" | {r['d1_all']:.2f} |")
    finally:
        scorer.close()


def default_workers() -> int:
    return max(1, min(2, len(os.sched_getaffinity(0))))
