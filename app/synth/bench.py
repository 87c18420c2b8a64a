"""Per-sample generation time of each family, in CPU seconds of one thread.

    OMP_NUM_THREADS=1 taskset -c 0 python -m app synth-bench --hw 192x640 --n 10
    OMP_NUM_THREADS=1 taskset -c 0 python -m app synth-bench --n 5          # family default sizes

CPU time rather than wall time, because the machines this runs on are shared: with OpenCV held to one
thread, the process's CPU time is what one free core would take. Texture caches are warmed first (the
first samples of a process decode their photos; later ones mostly reuse them).
"""

from __future__ import annotations

import time

import cv2
import numpy as np


def time_generation(families: tuple[str, ...], hw: tuple[int, int] | None, n: int, warmup: int = 4) -> dict:
    """family -> {"cpu_median_s", "cpu_mean_s", "cpu_max_s", "wall_median_s"} over seeds 0..n-1."""
    from app.synth.generate import make_sample

    cv2.setNumThreads(1)
    out = {}
    for family in families:
        for seed in range(warmup):
            make_sample(10_000 + seed, family, hw)
        cpu, wall = [], []
        for seed in range(n):
            t, c = time.perf_counter(), time.process_time()
            make_sample(seed, family, hw)
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        out[family] = {"cpu_median_s": float(np.median(cpu)), "cpu_mean_s": float(np.mean(cpu)),
                       "cpu_max_s": float(np.max(cpu)), "wall_median_s": float(np.median(wall))}
    return out


def report(families: tuple[str, ...], hw: tuple[int, int] | None, n: int) -> None:
    """Print :func:`time_generation`'s figures, one line per family."""
    for family, r in time_generation(families, hw, n).items():
        print(f"{family:7s} {hw or 'default'}: cpu median {r['cpu_median_s']:.3f} s, mean {r['cpu_mean_s']:.3f} s, "
              f"max {r['cpu_max_s']:.3f} s (wall median {r['wall_median_s']:.3f} s)")
