"""Prepared training samples: a synthetic scene plus the classical products the models consume.

Each sample is one ``.npz`` holding the wide and tele images, the tele in the W convention, the ground
truth, and SGBM's centre estimate with its classical completion (the prior channel of the correction
models). Computing SGBM and the completion once, when the sample is written, keeps them out of the
training loop, where 2 CPU cores cannot afford them. Sample ``i`` of a split always comes from
``split_seeds(split, n)[i]`` and family ``families[seed % len(families)]``, so a cache can be rebuilt
bit for bit and extended without touching what exists.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from app.dataclass_io import config_to_dict
from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.surround import CompletionConfig, complete_surround
from app.geometry import tele_to_wide_frame


CONFIG_FILE = "config.json"


def classical_config() -> dict:
    """The SGBM and completion settings the prepared products are computed with (today's defaults)."""
    return {"sgbm": config_to_dict(SgbmConfig()), "completion": config_to_dict(CompletionConfig())}


def check_cache_config(cache_dir: Path, writing: bool = False) -> dict:
    """The classical settings a cache was prepared with (recorded in its config.json when it is created).

    Reading an existing cache always works and returns what it was made with. Writing new samples into a
    cache made with other settings than today's defaults is refused, because its prior channel would then
    mean two different things.
    """
    path = Path(cache_dir) / CONFIG_FILE
    current = classical_config()
    if path.exists():
        stored = json.loads(path.read_text())
        if writing and stored != current:
            raise ValueError(f"{cache_dir} was prepared with other SGBM/completion settings than today's "
                             f"defaults ({path}); prepare the missing samples in a new cache folder")
        return stored
    Path(cache_dir).mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(current, indent=2) + "\n")
    return current


def sample_path(cache_dir: Path, split: str, index: int) -> Path:
    return Path(cache_dir) / split / f"{index:06d}.npz"


def prepare_one(seed: int, family: str, hw: tuple[int, int], zoom: float) -> dict[str, np.ndarray]:
    from app.synth import make_sample

    s = make_sample(seed, family, hw=hw, zoom=zoom)
    sgbm, sgbm_conf = classical_stereo(s.wide, s.tele, s.rig, SgbmConfig())
    completion, completion_conf = complete_surround(s.wide, sgbm, sgbm_conf, s.rig, CompletionConfig())
    return {
        "wide": s.wide, "tele": s.tele, "tele_w": tele_to_wide_frame(s.tele, s.rig),
        "disparity": s.disparity.astype(np.float32), "occlusion": s.occlusion,
        "tele_rect": np.asarray(s.rig.tele_rect, np.int32), "tele_hw": np.asarray(s.rig.tele_hw, np.int32),
        "sgbm": sgbm.astype(np.float32), "sgbm_conf": sgbm_conf.astype(np.float32),
        "completion": completion.astype(np.float32), "completion_conf": completion_conf.astype(np.float32),
        "seed": np.int64(seed), "family": np.asarray(family),
    }


def _write(args) -> str:
    path, seed, family, hw, zoom = args
    if path.exists():
        return "kept"
    data = prepare_one(seed, family, hw, zoom)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **data)
    os.replace(tmp, path)  # atomic: an interrupted run never leaves a half-written sample
    return "written"


def prepare_split(cache_dir: Path, split: str, n: int, families: tuple[str, ...], hw: tuple[int, int],
                  zoom: float = 2.0, workers: int = 1) -> None:
    """Write samples 0..n-1 of ``split`` that are not there yet, with a progress bar."""
    from app.synth import split_seeds

    out = Path(cache_dir) / split
    out.mkdir(parents=True, exist_ok=True)
    seeds = split_seeds(split, n)
    jobs = [(sample_path(cache_dir, split, i), seed, families[seed % len(families)], tuple(hw), zoom)
            for i, seed in enumerate(seeds)]
    todo = [j for j in jobs if not j[0].exists()]
    check_cache_config(cache_dir, writing=bool(todo))
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=f"prepare {split}", unit="sample")
    if workers <= 1:
        for job in todo:
            _write(job)
            bar.update()
    else:
        with ProcessPoolExecutor(workers) as ex:
            for _ in ex.map(_write, todo, chunksize=4):
                bar.update()
    bar.close()


def load_prepared(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
