"""A folder of pre-rendered synthetic samples: one compressed ``.npz`` per sample plus a manifest.

Layout of ``out_dir/split``::

    manifest.json          split, n, families, hw, zoom, and the file of every sample in seed order
    000000-street-0.npz    wide, tele, disparity, occlusion, rig fields, name, meta (JSON)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from app.geometry import TeleWideRig
from app.synth.generate import FAMILIES, family_for_seed, make_sample, split_seeds
from app.synth.sample import TeleWideSample

MANIFEST = "manifest.json"
FORMAT_VERSION = 1


def write_sample(path: str | Path, sample: TeleWideSample) -> None:
    """One sample as a compressed ``.npz``."""
    np.savez_compressed(
        path, wide=sample.wide, tele=sample.tele, disparity=sample.disparity, occlusion=sample.occlusion,
        wide_hw=np.array(sample.rig.wide_hw), tele_rect=np.array(sample.rig.tele_rect),
        tele_hw=np.array(sample.rig.tele_hw), name=np.array(sample.name),
        meta=np.array(json.dumps(sample.meta)), version=np.array(FORMAT_VERSION))


def read_cached(path: str | Path) -> TeleWideSample:
    """The :class:`TeleWideSample` stored by :func:`write_sample` / :func:`write_cache`."""
    with np.load(path, allow_pickle=False) as z:
        if int(z["version"]) != FORMAT_VERSION:
            raise ValueError(f"{path}: cache format {int(z['version'])}, this code reads {FORMAT_VERSION}")
        rig = TeleWideRig(tuple(int(v) for v in z["wide_hw"]), tuple(int(v) for v in z["tele_rect"]),
                          tuple(int(v) for v in z["tele_hw"]))
        return TeleWideSample(z["wide"], z["tele"], z["disparity"], z["occlusion"], rig, str(z["name"]),
                              json.loads(str(z["meta"])))


def write_cache(out_dir: str | Path, split: str, n: int, families: tuple[str, ...] = FAMILIES,
                hw: tuple[int, int] = (192, 640), zoom: float = 2.0, progress: bool = True) -> Path:
    """Render the first ``n`` seeds of ``split`` into ``out_dir/split`` and return that folder.

    Families alternate by seed (:func:`family_for_seed`). Files already present are kept, so an
    interrupted run resumes; a folder written with other parameters is refused rather than mixed.
    """
    families = tuple(families)
    for f in families:
        if f not in FAMILIES:
            raise ValueError(f"unknown family {f!r}; choose from {FAMILIES}")
    folder = Path(out_dir) / split
    folder.mkdir(parents=True, exist_ok=True)
    params = {"version": FORMAT_VERSION, "split": split, "families": list(families), "hw": [int(v) for v in hw],
              "zoom": float(zoom)}
    if (folder / MANIFEST).exists():
        old = json.loads((folder / MANIFEST).read_text())
        if {k: old.get(k) for k in params} != params:
            raise ValueError(f"{folder} holds a cache with other parameters ({ {k: old.get(k) for k in params} }); "
                             "use another folder")
    (folder / MANIFEST).write_text(json.dumps({**params, "n": 0, "files": [], "complete": False}))
    files = []
    seeds = split_seeds(split, n)
    for i, seed in enumerate(tqdm(seeds, desc=f"synth {split}", unit="sample", disable=not progress)):
        family = family_for_seed(seed, families)
        name = f"{i:06d}-{family}-{seed}.npz"
        path = folder / name
        if not path.exists():
            tmp = path.with_suffix(".tmp.npz")
            write_sample(tmp, make_sample(seed, family, hw, zoom))
            tmp.replace(path)  # atomic: a killed run never leaves a truncated sample behind
        files.append(name)
    (folder / MANIFEST).write_text(json.dumps({**params, "n": n, "files": files, "complete": True}, indent=1))
    return folder


def cached_files(folder: str | Path) -> list[Path]:
    """The sample files of a cache folder, from its manifest (seed order)."""
    folder = Path(folder)
    manifest = json.loads((folder / MANIFEST).read_text())
    return [folder / f for f in manifest["files"]]
