"""Prepared training samples: a synthetic scene plus the classical products the models consume.

Each sample is one ``.npz`` holding the wide and tele images, the tele in the W convention, the ground
truth, and SGBM's centre estimate with its classical completion (the prior channel of the correction
models). Computing SGBM and the completion once, when the sample is written, keeps them out of the
training loop, where 2 CPU cores cannot afford them. Sample ``i`` of a split always comes from
``split_seeds(split, n)[i]`` and family ``families[seed % len(families)]``, so a cache can be rebuilt
bit for bit and extended without touching what exists.

Two ways to render (``render``):

- ``native``: the scene is rendered at the training size and SGBM runs there. Cheap, but it is not what
  the service does: the service gets full-size photos, runs SGBM and the completion at full size, and
  resizes to the networks' working width. A model trained natively scored 34.6 % D1 on its own validation
  and 56.9 % through the pipeline.
- ``full``: the scene is rendered at its family's full size (the evaluation's size), SGBM and the
  completion run there with today's settings, and everything is brought to the working grid with the
  predictor's own resampling (:mod:`app.geometry.work_grid`). Samples then differ in height (street
  116 x 384, indoor 216 x 384); the trainer pads and crops them to one batch shape.
"""

from __future__ import annotations

import json
import os
import shutil
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from app.dataclass_io import config_to_dict
from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.completion import CompletionConfig, complete_surround
from app.geometry import tele_to_wide_frame
from app.geometry.conventions import place_in_wide_frame
from app.geometry.resample import resize_map
from app.geometry.work_grid import resize_image, to_work_map, to_work_samples, work_hw, work_scale
from app.training.config import RENDERS

CONFIG_FILE = "config.json"


@dataclass(frozen=True)
class Rendering:
    """How a cache's scenes become samples.

    mode: ``native`` renders at the training size; ``full`` renders at the family's full size and
        resizes to ``work_width`` the way the predictor does.
    camera_effects: False renders with ideal sensors (no exposure, white-balance, blur or noise
        differences): the data ablation of the camera randomisation.
    """

    mode: str = "native"
    work_width: int = 0
    camera_effects: bool = True

    def __post_init__(self) -> None:
        if self.mode not in RENDERS:
            raise ValueError(f"render must be one of {RENDERS}, got {self.mode!r}")
        if self.mode == "full" and self.work_width <= 0:
            raise ValueError("a full render needs the working width it is resized to")

    def record(self) -> dict | None:
        """The cache config's render block; None for the plain native render, so caches written before
        there was a choice still read as what they are."""
        if self == Rendering():
            return None
        out = {"mode": self.mode, "work_width": self.work_width if self.mode == "full" else 0}
        if not self.camera_effects:
            out["camera_effects"] = False
        return out


def classical_config(rendering: Rendering = Rendering()) -> dict:
    """What a cache's samples are computed with: today's SGBM and completion settings, and how they were
    rendered."""
    out = {"sgbm": config_to_dict(SgbmConfig()), "completion": config_to_dict(CompletionConfig())}
    render = rendering.record()
    if render is not None:
        out["render"] = render
    return out


def check_cache_config(cache_dir: Path, writing: bool = False, rendering: Rendering = Rendering()) -> dict:
    """The classical settings a cache was prepared with (recorded in its config.json when it is created).

    Reading an existing cache always works and returns what it was made with. Writing new samples into a
    cache made with other settings than today's defaults is refused, because its prior channel would then
    mean two different things.
    """
    path = Path(cache_dir) / CONFIG_FILE
    current = classical_config(rendering)
    if path.exists():
        stored = json.loads(path.read_text())
        if writing and stored != current:
            raise ValueError(f"{cache_dir} was prepared with other SGBM/completion settings or another render "
                             f"than asked ({path}); prepare the missing samples in a new cache folder")
        return stored
    Path(cache_dir).mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(current, indent=2) + "\n")
    return current


def sample_path(cache_dir: Path, split: str, index: int) -> Path:
    return Path(cache_dir) / split / f"{index:06d}.npz"


def prepare_one(seed: int, family: str, hw: tuple[int, int], zoom: float,
                rendering: Rendering = Rendering()) -> dict[str, np.ndarray]:
    """One prepared sample: rendered at ``hw`` (native), or at the family's full size and resized to the
    working width (full)."""
    from app.synth import make_sample

    full = rendering.mode == "full"
    s = make_sample(seed, family, hw=None if full else hw, zoom=zoom, camera_effects=rendering.camera_effects)
    sgbm, sgbm_conf = classical_stereo(s.wide, s.tele, s.rig, SgbmConfig())
    completion, completion_conf = complete_surround(s.wide, sgbm, sgbm_conf, s.rig, CompletionConfig())
    meta = {"seed": np.int64(seed), "family": np.asarray(family), "tele_hw": np.asarray(s.rig.tele_hw, np.int32)}
    if full:
        return {**_on_work_grid(s, sgbm, sgbm_conf, completion, completion_conf, rendering.work_width), **meta}
    return {
        "wide": s.wide, "tele": s.tele, "tele_w": tele_to_wide_frame(s.tele, s.rig),
        "disparity": s.disparity.astype(np.float32), "occlusion": s.occlusion,
        "tele_rect": np.asarray(s.rig.tele_rect, np.int32),
        "sgbm": sgbm.astype(np.float32), "sgbm_conf": sgbm_conf.astype(np.float32),
        "completion": completion.astype(np.float32), "completion_conf": completion_conf.astype(np.float32),
        **meta,
    }


def _on_work_grid(s, sgbm: np.ndarray, sgbm_conf: np.ndarray, completion: np.ndarray,
                  completion_conf: np.ndarray, work_width: int) -> dict[str, np.ndarray]:
    """A full-size sample and its classical products on the working grid, resampled as the predictor
    resamples its inputs: the image by area, the completion as a dense map, SGBM as the point samples the
    sparse channel picks. The ground truth is point-sampled too, so every target is a real surface's
    disparity, not an average across a depth edge. The tele image itself is dropped (only its W-convention
    placement is trained on); it would triple the cache."""
    hw = work_hw(s.wide.shape[:2], work_width)
    k = work_scale(s.wide.shape[:2], work_width)
    rect = s.rig.rect_for_size(hw)
    return {
        "wide": resize_image(s.wide, hw), "tele_w": place_in_wide_frame(s.tele, hw, rect),
        "disparity": to_work_samples(s.disparity, hw, k),
        "occlusion": to_work_samples(s.occlusion, hw, 1.0) > 0.5,
        "tele_rect": np.asarray(rect, np.int32),
        "sgbm": to_work_samples(sgbm, hw, k),
        "sgbm_conf": to_work_samples(sgbm_conf, hw, 1.0),
        "completion": to_work_map(completion, hw, k),
        "completion_conf": resize_map(np.asarray(completion_conf, np.float32), hw),
    }


def _write(args) -> str:
    path, seed, family, hw, zoom, rendering = args
    if path.exists():
        return "kept"
    data = prepare_one(seed, family, hw, zoom, rendering)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **data)
    os.replace(tmp, path)  # atomic: an interrupted run never leaves a half-written sample
    return "written"


def prepare_split(cache_dir: Path, split: str, n: int, families: tuple[str, ...], hw: tuple[int, int],
                  zoom: float = 2.0, workers: int = 1, rendering: Rendering = Rendering()) -> None:
    """Write samples 0..n-1 of ``split`` that are not there yet, with a progress bar."""
    from app.synth import split_seeds

    out = Path(cache_dir) / split
    out.mkdir(parents=True, exist_ok=True)
    seeds = split_seeds(split, n)
    jobs = [(sample_path(cache_dir, split, i), seed, families[seed % len(families)], tuple(hw), zoom, rendering)
            for i, seed in enumerate(seeds)]
    todo = [j for j in jobs if not j[0].exists()]
    check_cache_config(cache_dir, writing=bool(todo), rendering=rendering)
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


def _write_real(args) -> str:
    path, root, scene, work_width = args
    if path.exists():
        return "kept"
    from app.training.realstereo import read_real_scene

    s = read_real_scene(root, scene)
    sgbm, sgbm_conf = classical_stereo(s.wide, s.tele, s.rig, SgbmConfig())
    completion, completion_conf = complete_surround(s.wide, sgbm, sgbm_conf, s.rig, CompletionConfig())
    data = {**_on_work_grid(s, sgbm, sgbm_conf, completion, completion_conf, work_width),
            "kind": np.asarray(scene.kind), "name": np.asarray(scene.name),
            "full_w": np.int32(s.wide.shape[1]), "tele_hw": np.asarray(s.rig.tele_hw, np.int32)}
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **data)
    os.replace(tmp, path)
    return "written"


def real_split_file(data) -> Path:
    """The split a ``source: realstereo`` config trains on: its ``split_file``, else the committed one."""
    from app.training.realstereo import SPLIT_FILE

    return Path(data.split_file) if data.split_file else SPLIT_FILE


def real_split_sizes(cfg) -> tuple[int, int]:
    """(train, val) sample counts of a ``source: realstereo`` config: the sizes of its splits."""
    from app.training.realstereo import split_scenes

    split_file = real_split_file(cfg.data)
    return tuple(len(split_scenes(cfg.data.root, split, split_file=split_file)) for split in ("train", "val"))


def _lent_samples(lend_cache: Path, cache_dir: Path) -> dict[str, Path]:
    """Scene name -> prepared sample of ``lend_cache``; its settings (config.json) become ``cache_dir``'s,
    so a lent sample means what the cache says it means (a cache of other settings refuses to lend)."""
    lent_config = lend_cache / CONFIG_FILE
    if not lent_config.exists():
        raise FileNotFoundError(f"data.lend_cache {lend_cache} holds no prepared cache ({CONFIG_FILE} missing)")
    own = cache_dir / CONFIG_FILE
    cache_dir.mkdir(parents=True, exist_ok=True)
    if not own.exists():
        shutil.copyfile(lent_config, own)
    elif json.loads(own.read_text()) != json.loads(lent_config.read_text()):
        raise ValueError(f"{cache_dir} and its data.lend_cache {lend_cache} were prepared with other settings")
    out = {}
    for path in sorted(lend_cache.glob("*/*.npz")):
        with np.load(path, allow_pickle=False) as z:
            out[str(z["name"])] = path
    return out


def _link_or_copy(source: Path, target: Path) -> None:
    try:
        os.link(source, target)
    except OSError:  # another file system
        shutil.copyfile(source, target)


def prepare_real(cfg, workers: int = 1) -> None:
    """Prepare both splits of the real stereo folder: sample i of a split is its i-th scene in
    ``scenes.tsv`` order, with SGBM and the completion computed at full size with today's settings, or
    linked from ``data.lend_cache`` where that cache holds the scene."""
    from app.training.realstereo import split_scenes

    d = cfg.data
    rendering = Rendering("full", cfg.work_width)
    split_file = real_split_file(d)
    lent = _lent_samples(Path(d.lend_cache), Path(d.cache_dir)) if d.lend_cache else {}
    for split in ("train", "val"):
        scenes = split_scenes(d.root, split, split_file=split_file)
        out = Path(d.cache_dir) / split
        out.mkdir(parents=True, exist_ok=True)
        jobs = [(sample_path(d.cache_dir, split, i), d.root, sc, cfg.work_width) for i, sc in enumerate(scenes)]
        for path, _, scene, _ in jobs:
            if scene.name in lent and not path.exists():
                _link_or_copy(lent[scene.name], path)
        todo = [j for j in jobs if not j[0].exists()]
        check_cache_config(Path(d.cache_dir), writing=bool(todo), rendering=rendering)
        bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=f"prepare real {split}", unit="pair")
        with ProcessPoolExecutor(max(1, workers)) as ex:
            for _ in ex.map(_write_real, todo):
                bar.update()
        bar.close()


def prepare_data(cfg, workers: int = 1) -> None:
    """Prepare the train and val splits a :class:`~app.training.config.TrainConfig` reads."""
    d = cfg.data
    if d.source == "realstereo":
        prepare_real(cfg, workers)
        return
    rendering = Rendering(d.render, cfg.work_width if d.render == "full" else 0, d.camera_effects)
    for split, n in (("train", d.n_train), ("val", d.n_val)):
        prepare_split(Path(d.cache_dir), split, n, d.families, d.hw, d.zoom, workers, rendering)


def load_prepared(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
