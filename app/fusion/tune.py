"""Parameter search for the classical pipeline (SGBM centre + surround completion) on synthetic
validation data, and the measurement of the chosen defaults on synthetic test data and on Middlebury
Motorcycle. Motorcycle is only measured, never searched on.

    python -m app tune tune --n 24     # the grids on split_seeds("val", 24)
    python -m app tune measure --n 24  # defaults on split_seeds("test", 24) and Motorcycle

Both print markdown tables (the ones in docs/tuning.md). The search is staged (coordinate-wise), not a
full product: SGBM first (scored by D1-all with the starting completion), then the background planes,
then the geodesic fill and the FGS fill on top of the chosen planes; each stage keeps the previous
winners.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from app.evaluation import MetricAccumulator
from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.completion import (
    CompletionConfig,
    FgsFillConfig,
    GeodesicConfig,
    PlaneConfig,
    complete_surround,
)
from app.geometry import TeleWideRig

# working sizes per synthetic family (others use the generator's default)
FAMILY_HW = {"street": (240, 720), "indoor": (270, 480)}

SGBM_GRID = {"block_size": (7, 9, 11), "p2_per_px": (96, 160, 256), "uniqueness_ratio": (5, 10, 15)}
SGBM_GRID_2 = {"photometric": ("meanstd", "hist"), "pad": (True, False), "speckle_window": (0, 100),
               "lr_max_diff_px": (1.0, 2.0)}
PLANE_GRID = {"n_bands": (4, 6, 8), "quantile": (0.5, 0.7, 1.0), "vertical": ("plane", "constant"),
              "behind_penalty": (0.0, 1.0)}
GEODESIC_GRID = {"sigma_color": (5.0, 10.0, 20.0), "cutoff_px": (100.0, 200.0, 400.0)}
FGS_GRID = {"lam": (100.0, 300.0, 1000.0), "sigma_color": (1.0, 2.0, 4.0)}

# The search starts from the winners of the previous round on the same validation data (docs/tuning.md,
# rounds 1-3), written out so that re-running reproduces the recorded tables whatever the defaults are.
START_SGBM = SgbmConfig(block_size=9, p1_per_px=8, p2_per_px=160, uniqueness_ratio=10, speckle_window=100,
                        speckle_range=2, pre_filter_cap=31, lr_max_diff_px=1.0, pad=True,
                        photometric="meanstd", use_wls=False)
START_COMPLETION = CompletionConfig(
    method="geodesic",
    planes=PlaneConfig(n_bands=8, quantile=1.0, vertical="plane", inlier_px=1.0, ransac_iters=64,
                       behind_penalty=0.0, min_points=30, max_points=1000),
    geodesic=GeodesicConfig(sigma_color=10.0, cutoff_px=200.0, scale=0.5, blur_px=1.0),
    fgs=FgsFillConfig(lam=300.0, sigma_color=2.0, min_support=0.02),
    decay_px=50.0, plane_confidence=0.1)

# Middlebury 2014 Motorcycle's calib.txt gives ndisp=270 at 2964 px width; skimage's copy is 741 wide
MOTORCYCLE_MAX_DISP_PX = 270 * 741 / 2964


@dataclasses.dataclass(frozen=True)
class Pair:
    """One evaluation pair: images, ground truth (wide px, NaN/inf/0 = unlabelled) and rig."""

    name: str
    wide: np.ndarray
    tele: np.ndarray
    disparity: np.ndarray
    rig: TeleWideRig


def synthetic_pairs(split: str, n: int) -> list[Pair]:
    """``n`` synthetic samples of ``split``, the families taken in turn."""
    from app.synth import FAMILIES, make_sample, split_seeds  # heavy, and only needed here

    pairs = []
    for i, seed in enumerate(split_seeds(split, n)):
        family = FAMILIES[i % len(FAMILIES)]
        s = make_sample(seed, family, hw=FAMILY_HW.get(family))
        pairs.append(Pair(s.name, s.wide, s.tele, s.disparity, s.rig))
    return pairs


def fingerprint(pairs: list[Pair]) -> str:
    """A short sha256 of the pairs' images and ground truth: says whether two runs saw the same data
    (the synthetic generator may change between runs)."""
    h = hashlib.sha256()
    for p in pairs:
        for a in (p.wide, p.tele, p.disparity):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:12]


def motorcycle_pair() -> Pair:
    """Middlebury Motorcycle as the paper builds a tele-wide pair: the left image is the wide image, the
    tele image is the right image's centred crop of half width and height (same pixels per wide pixel)."""
    from skimage.data import stereo_motorcycle

    left, right, disp = stereo_motorcycle()
    h, w = left.shape[:2]
    rig = TeleWideRig.centred((h, w), 2.0, tele_hw=(round(h / 2), round(w / 2)))
    if rig.rect_hw != rig.tele_hw:
        raise RuntimeError(f"crop {rig.rect_hw} and tele {rig.tele_hw} differ")
    return Pair("motorcycle", left, np.ascontiguousarray(right[rig.slices]), disp.astype(np.float32), rig)


def grid(base, axes: dict[str, Sequence]) -> Iterable:
    """Every combination of ``axes`` applied to the frozen dataclass ``base``."""
    names = list(axes)
    for values in itertools.product(*(axes[k] for k in names)):
        yield dataclasses.replace(base, **dict(zip(names, values)))


def centres(pairs: list[Pair], sgbm: SgbmConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """SGBM (disparity, confidence) of every pair."""
    return [classical_stereo(p.wide, p.tele, p.rig, sgbm) for p in pairs]


def score(pairs: list[Pair], cents: list[tuple[np.ndarray, np.ndarray]],
          completion: CompletionConfig) -> dict:
    """Pixel-pooled metrics of SGBM centre + ``completion`` over ``pairs``."""
    acc = MetricAccumulator()
    for p, (d, c) in zip(pairs, cents):
        dense, _ = complete_surround(p.wide, d, c, p.rig, completion)
        acc.add(dense, p.disparity, p.rig)
    return acc.result()


def best_of(candidates: Iterable, evaluate: Callable[[object], dict], key: str, fields: Sequence[str],
            label: str) -> tuple[object, list[tuple[object, dict]]]:
    """Evaluate every candidate, print a markdown table of ``fields`` and the metrics, return the one
    with the lowest ``key``."""
    rows = [(c, evaluate(c)) for c in candidates]
    rows.sort(key=lambda r: r[1][key])
    print(f"\n### {label} (sorted by {key})\n")
    print("| " + " | ".join(list(fields) + ["D1-all", "D1-cen", "D1-sur", "EPE-all"]) + " |")
    print("|" + "---|" * (len(fields) + 4))
    for c, r in rows:
        vals = [str(getattr(c, f)) for f in fields]
        print("| " + " | ".join(vals + [f"{r['d1_all']:.2f}", f"{r['d1_cen']:.2f}", f"{r['d1_sur']:.2f}",
                                        f"{r['epe_all']:.2f}"]) + " |")
    return rows[0][0], rows


def max_disparity(pairs: list[Pair]) -> float:
    """SGBM's range: the 99.9th percentile of the ground truth inside the tele FOVs of ``pairs`` (the only
    place SGBM matches), wide px, rounded up to a multiple of 8."""
    gt = np.concatenate([p.disparity[p.rig.slices][np.isfinite(p.disparity[p.rig.slices])] for p in pairs])
    return float(8 * np.ceil(np.percentile(gt, 99.9) / 8))


def tune(n: int) -> tuple[SgbmConfig, CompletionConfig]:
    """The staged search on split_seeds('val', n); prints every stage's table and the winners."""
    t0 = time.perf_counter()
    pairs = synthetic_pairs("val", n)
    sgbm = dataclasses.replace(START_SGBM, max_disparity_wide_px=max_disparity(pairs))
    print(f"{len(pairs)} val samples, data sha256 {fingerprint(pairs)} "
          f"({time.perf_counter() - t0:.0f} s to render); SGBM range {sgbm.max_disparity_wide_px} wide px")
    base_completion = START_COMPLETION

    def sgbm_score(cfg: SgbmConfig) -> dict:
        return score(pairs, centres(pairs, cfg), base_completion)

    # scored by the final objective (D1-all of SGBM + completion), not by D1-cen alone: a sparser SGBM can
    # win the centre while handing the completion worse seeds (round 4 in docs/tuning.md)
    sgbm, _ = best_of(grid(sgbm, SGBM_GRID), sgbm_score, "d1_all", list(SGBM_GRID), "SGBM, stage 1")
    sgbm, _ = best_of(grid(sgbm, SGBM_GRID_2), sgbm_score, "d1_all", list(SGBM_GRID_2), "SGBM, stage 2")
    cents = centres(pairs, sgbm)

    def planes_score(p):
        return score(pairs, cents, dataclasses.replace(base_completion, method="planes", planes=p))

    planes, _ = best_of(grid(base_completion.planes, PLANE_GRID), planes_score, "d1_all", list(PLANE_GRID),
                        "background planes alone")
    base_completion = dataclasses.replace(base_completion, planes=planes)

    def geo_score(g):
        return score(pairs, cents, dataclasses.replace(base_completion, method="geodesic", geodesic=g))

    def fgs_score(f):
        return score(pairs, cents, dataclasses.replace(base_completion, method="fgs", fgs=f))

    geodesic, _ = best_of(grid(base_completion.geodesic, GEODESIC_GRID), geo_score, "d1_all",
                          list(GEODESIC_GRID), "geodesic fill + planes (prop)")
    fgs, _ = best_of(grid(base_completion.fgs, FGS_GRID), fgs_score, "d1_all", list(FGS_GRID),
                     "FGS fill + planes")
    completion = dataclasses.replace(base_completion, geodesic=geodesic, fgs=fgs)
    row = score(pairs, cents, dataclasses.replace(completion, method="row"))
    print(f"\nrow fill with the chosen SGBM: D1-all {row['d1_all']:.2f}")
    print(f"\nwinner SGBM: {sgbm}\nwinner completion: {completion}\n"
          f"total {time.perf_counter() - t0:.0f} s")
    return sgbm, completion


MEASURED = (("SGBM + row fill", "row"), ("SGBM + prop (planes + geodesic)", "geodesic"),
            ("SGBM + fgs_fill", "fgs"), ("SGBM + planes alone", "planes"))
METRIC_KEYS = ("d1_all", "d1_cen", "d1_sur", "epe_all", "epe_cen", "epe_sur")
METRIC_NAMES = ("D1-all", "D1-cen", "D1-sur", "EPE-all", "EPE-cen", "EPE-sur")


def _family(pair: Pair) -> str:
    return pair.name.split("-")[0]


def measure_table(pairs: list[Pair], sgbm: SgbmConfig, label: str) -> None:
    """Print D1/EPE of SGBM alone and SGBM + each completion on ``pairs``, then D1-all per family when
    the pairs come from several."""
    cents = centres(pairs, sgbm)
    print(f"\n### {label} (data sha256 {fingerprint(pairs)})\n")
    print("| method | " + " | ".join(METRIC_NAMES) + " |\n|---|" + "---|" * len(METRIC_NAMES))
    sgbm_only = MetricAccumulator()
    for p, (d, _) in zip(pairs, cents):
        sgbm_only.add(d, p.disparity, p.rig)
    rows = [("SGBM alone (holes and surround count as wrong)", sgbm_only.result())]
    rows += [(name, score(pairs, cents, CompletionConfig(method=method))) for name, method in MEASURED]
    for name, r in rows:
        print(f"| {name} | " + " | ".join(f"{r[k]:.2f}" for k in METRIC_KEYS) + " |")
    families = sorted({_family(p) for p in pairs})
    if len(families) < 2:
        return
    print("\nD1-all / D1-sur per family:\n")
    print("| method | " + " | ".join(families) + " |\n|---|" + "---|" * len(families))
    for name, method in MEASURED:
        cells = []
        for fam in families:
            sel = [i for i, p in enumerate(pairs) if _family(p) == fam]
            r = score([pairs[i] for i in sel], [cents[i] for i in sel], CompletionConfig(method=method))
            cells.append(f"{r['d1_all']:.1f} / {r['d1_sur']:.1f}")
        print(f"| {name} | " + " | ".join(cells) + " |")


def time_completion(hw: tuple[int, int] = (375, 1242), repeats: int = 5) -> None:
    """Print the median time of each completion method on a synthetic street sample of size ``hw``."""
    from app.synth import make_sample, split_seeds

    s = make_sample(split_seeds("test", 1)[0], "street", hw=hw)
    d, c = classical_stereo(s.wide, s.tele, s.rig)
    print(f"\n### completion time at {hw[0]}x{hw[1]} (median of {repeats}; wall and process CPU time)\n")
    for method in ("row", "planes", "geodesic", "fgs"):
        wall, cpu = [], []
        for _ in range(repeats):
            t, p = time.perf_counter(), time.process_time()
            complete_surround(s.wide, d, c, s.rig, CompletionConfig(method=method))
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - p)
        print(f"- {method}: {np.median(wall) * 1000:.0f} ms wall, {np.median(cpu) * 1000:.0f} ms CPU")


def measure(n: int) -> None:
    """The measurement table with the current defaults: synthetic test seeds and Motorcycle."""
    measure_table(synthetic_pairs("test", n), SgbmConfig(), f"synthetic test, split_seeds('test', {n})")
    moto = dataclasses.replace(SgbmConfig(), max_disparity_wide_px=MOTORCYCLE_MAX_DISP_PX)
    measure_table([motorcycle_pair()], moto, "Middlebury Motorcycle (500x741, tele = right centre crop)")
    time_completion()
