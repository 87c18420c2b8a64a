"""Tele-wide samples for training and evaluation: readers of real stereo datasets and the synthetic
torch dataset.

Real datasets are ordinary stereo pairs; each becomes the paper's tele-wide sample (Sec. IV): the left
image is the wide image, and the centre crop of the right image, half its width and half its height,
is the tele image. The tele therefore keeps the right image's resolution (tele_hw equals the rect
size, ``tele_px_per_wide_px == 1``) and the left disparity is its GT unchanged.

Occlusion, where a reader cannot read it from the dataset, is derived from dense GT with
:func:`app.synth.occlusion.occlusion_from_disparity`; for sparse GT it is all False.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from app.formats import read_kitti_png, read_pfm
from app.geometry import TeleWideRig, tele_to_wide_frame
from app.synth.cache import MANIFEST, cached_files, read_cached
from app.synth.generate import FAMILIES, family_for_seed, make_sample, split_seeds
from app.synth.occlusion import occlusion_from_disparity
from app.synth.sample import TeleWideSample

PAPER_ZOOM = 2.0
SCENEFLOW_PASSES = ("frames_cleanpass", "frames_finalpass")


# -- building a tele-wide sample from a stereo pair ------------------------------------------------
def paper_rig(wide_hw: tuple[int, int]) -> TeleWideRig:
    """The paper's rig for a stereo pair of size ``wide_hw``: the centred half-size rect, with a tele
    image of exactly the rect's pixels."""
    rect_hw = TeleWideRig.centred(wide_hw, PAPER_ZOOM).rect_hw
    return TeleWideRig.centred(wide_hw, PAPER_ZOOM, tele_hw=rect_hw)


def from_stereo_pair(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, name: str,
                     occlusion: np.ndarray | None = None, meta: dict | None = None) -> TeleWideSample:
    """The tele-wide sample of a rectified stereo pair.

    Args:
        left, right: (H, W, 3) uint8 RGB.
        disparity: (H, W) left disparity in pixels, NaN (or inf, or <= 0) invalid.
        occlusion: (H, W) bool if the dataset knows it; all False otherwise.
    """
    if left.shape != right.shape or left.ndim != 3:
        raise ValueError(f"{name}: left {left.shape} and right {right.shape} must be the same (H, W, 3)")
    d = np.asarray(disparity, np.float32).copy()
    if d.shape != left.shape[:2]:
        raise ValueError(f"{name}: disparity {d.shape} does not match the images {left.shape[:2]}")
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    rig = paper_rig(left.shape[:2])
    occ = np.zeros(d.shape, bool) if occlusion is None else np.asarray(occlusion, bool)
    return TeleWideSample(np.ascontiguousarray(left), np.ascontiguousarray(right[rig.slices]), d, occ, rig, name,
                          dict(meta or {}))


def read_rgb(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an image file (8-bit PNG or JPEG)."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"cannot read an image from {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# -- SceneFlow ------------------------------------------------------------------------------------
def read_sceneflow(left_png: str | Path, right_png: str | Path, disp_pfm: str | Path) -> TeleWideSample:
    """A SceneFlow pair (960 x 540, dense left disparity in a PFM). Occlusion comes from the dense GT."""
    d = read_pfm(disp_pfm)
    name = "sceneflow-" + "-".join(Path(left_png).with_suffix("").parts[-4:])
    return from_stereo_pair(read_rgb(left_png), read_rgb(right_png), d, name, occlusion_from_disparity(d),
                            {"dataset": "sceneflow"})


def sceneflow_triplets(root: str | Path, passes: tuple[str, ...] = SCENEFLOW_PASSES) -> list[tuple[Path, Path, Path]]:
    """(left png, right png, disparity pfm) of every frame under ``root``, sorted.

    SceneFlow keeps ``<pass>/<subset>/.../left/0006.png`` next to ``disparity/<subset>/.../left/0006.pfm``;
    the disparity path replaces the pass folder with ``disparity``. Frames without both a right image
    and a disparity file are skipped.
    """
    out = []
    for left in sorted(Path(root).rglob("left/*.png")):
        parts = list(left.parts)
        hits = [i for i, p in enumerate(parts) if p in passes]
        if not hits:
            continue
        right = left.parent.parent / "right" / left.name
        disp_parts = parts.copy()
        disp_parts[hits[-1]] = "disparity"
        disp = Path(*disp_parts).with_suffix(".pfm")
        if right.exists() and disp.exists():
            out.append((left, right, disp))
    return out


def iter_sceneflow(root: str | Path, passes: tuple[str, ...] = SCENEFLOW_PASSES) -> Iterator[TeleWideSample]:
    for left, right, disp in sceneflow_triplets(root, passes):
        yield read_sceneflow(left, right, disp)


# -- KITTI 2015 ------------------------------------------------------------------------------------
def read_kitti2015(folder: str | Path, index: int) -> TeleWideSample:
    """Frame ``index`` of a KITTI 2015 split folder (``training`` or ``testing``).

    Reads ``image_2`` (left), ``image_3`` (right) and ``disp_occ_0`` (16-bit PNG, d = value / 256,
    0 = no LiDAR point); without ``disp_occ_0`` (the test split) the GT is all NaN. Where
    ``disp_noc_0`` exists too, occlusion is the pixels that have GT in ``disp_occ_0`` only.
    """
    folder = Path(folder)
    stem = f"{index:06d}_10.png"
    left, right = read_rgb(folder / "image_2" / stem), read_rgb(folder / "image_3" / stem)
    occ_path, noc_path = folder / "disp_occ_0" / stem, folder / "disp_noc_0" / stem
    if occ_path.exists():
        d = read_kitti_png(occ_path)
    else:
        d = np.full(left.shape[:2], np.nan, np.float32)
    occlusion = None
    if occ_path.exists() and noc_path.exists():
        occlusion = np.isfinite(d) & ~np.isfinite(read_kitti_png(noc_path))
    return from_stereo_pair(left, right, d, f"kitti2015-{index:06d}", occlusion, {"dataset": "kitti2015"})


def kitti2015_indices(folder: str | Path) -> list[int]:
    """Indices of the frames in ``folder/image_2`` (``NNNNNN_10.png``), sorted."""
    return sorted(int(p.name[:6]) for p in (Path(folder) / "image_2").glob("*_10.png"))


def iter_kitti2015(folder: str | Path) -> Iterator[TeleWideSample]:
    for index in kitti2015_indices(folder):
        yield read_kitti2015(folder, index)


# -- Middlebury -------------------------------------------------------------------------------------
def read_middlebury(folder: str | Path) -> TeleWideSample:
    """A Middlebury scene folder: ``im0.png``, ``im1.png`` and ``disp0.pfm`` (``disp0GT.pfm`` in the
    evaluation-v3 layout); ``inf`` marks unknown disparity. Occlusion comes from the dense GT."""
    folder = Path(folder)
    disp_path = next((folder / n for n in ("disp0.pfm", "disp0GT.pfm") if (folder / n).exists()), None)
    if disp_path is None:
        raise FileNotFoundError(f"{folder} has no disp0.pfm or disp0GT.pfm")
    d = read_pfm(disp_path)
    return from_stereo_pair(read_rgb(folder / "im0.png"), read_rgb(folder / "im1.png"), d,
                            f"middlebury-{folder.name}", occlusion_from_disparity(d), {"dataset": "middlebury"})


def iter_middlebury(root: str | Path) -> Iterator[TeleWideSample]:
    """Every scene folder under ``root`` that holds an ``im0.png``, sorted."""
    for im0 in sorted(Path(root).rglob("im0.png")):
        yield read_middlebury(im0.parent)


# -- the motorcycle pair shipped with scikit-image --------------------------------------------------
def motorcycle_sample() -> TeleWideSample:
    """Middlebury 2014's Motorcycle at 741 x 500, from ``skimage.data.stereo_motorcycle()`` (no
    download): a real pair with dense GT, handy for smoke tests and demos."""
    from skimage.data import stereo_motorcycle

    left, right, disp = stereo_motorcycle()
    d = np.asarray(disp, np.float32)
    d[~np.isfinite(d)] = np.nan
    return from_stereo_pair(left, right, d, "middlebury-motorcycle", occlusion_from_disparity(d),
                            {"dataset": "middlebury"})


# -- tensors -----------------------------------------------------------------------------------------
def _image_tensor(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))).float().div_(255.0)


def sample_to_tensors(sample: TeleWideSample) -> dict:
    """The training view of a sample.

    Returns a dict with
        wide: (3, H, W) float32 in [0, 1];
        tele_w: (3, H, W) float32 in [0, 1], the tele in the W convention (resized into its rect,
            zeros elsewhere, :func:`app.geometry.tele_to_wide_frame`);
        tele: (3, h, w) float32 in [0, 1], the tele at its own resolution;
        disparity: (H, W) float32 wide pixels, 0 where invalid; valid: (H, W) bool;
        occlusion, tele_mask: (H, W) bool; tele_rect: (4,) int64 (x0, y0, x1, y1); name: str.
    """
    valid = sample.valid
    return {
        "wide": _image_tensor(sample.wide),
        "tele_w": _image_tensor(tele_to_wide_frame(sample.tele, sample.rig)),
        "tele": _image_tensor(sample.tele),
        "disparity": torch.from_numpy(np.where(valid, sample.disparity, 0).astype(np.float32)),
        "valid": torch.from_numpy(valid),
        "occlusion": torch.from_numpy(sample.occlusion.copy()),
        "tele_mask": torch.from_numpy(sample.rig.tele_mask()),
        "tele_rect": torch.tensor(sample.rig.tele_rect, dtype=torch.int64),
        "name": sample.name,
    }


class SyntheticTeleWide(Dataset):
    """Synthetic tele-wide samples of one split, rendered on the fly or read from a cache.

    Args:
        split: "train" | "val" | "test" (disjoint seeds, see :func:`app.synth.split_seeds`).
        n: number of samples (at most the cache's size when reading one).
        hw: wide image (H, W); a cache must have been written at this size (None: the cache's size,
            or (192, 640) on the fly).
        families: scene families, alternating by seed (None: the cache's, or all of them).
        zoom: tele zoom (None: the cache's, or 2).
        cache_dir: the ``out_dir`` given to :func:`app.synth.write_cache`; samples are then read from
            ``cache_dir/split`` instead of rendered.
    Items are the dicts of :func:`sample_to_tensors`.
    """

    def __init__(self, split: str = "train", n: int = 1000, hw: tuple[int, int] | None = None,
                 families: tuple[str, ...] | None = None, zoom: float | None = None,
                 cache_dir: str | Path | None = None) -> None:
        self.split = split
        self.seeds = split_seeds(split, n)
        self.files: list[Path] | None = None
        if cache_dir is not None:
            folder = Path(cache_dir) / split
            manifest = json.loads((folder / MANIFEST).read_text())
            cached = {"hw": tuple(manifest["hw"]), "families": tuple(manifest["families"]),
                      "zoom": float(manifest["zoom"])}
            asked = {"hw": None if hw is None else tuple(hw), "families": None if families is None else tuple(families),
                     "zoom": None if zoom is None else float(zoom)}
            for key, value in asked.items():
                if value is not None and value != cached[key]:
                    raise ValueError(f"{folder} was written with {key} {cached[key]}, not {value}")
            self.files = cached_files(folder)[:n]
            hw, families, zoom = cached["hw"], cached["families"], cached["zoom"]
        self.hw = tuple(hw or (192, 640))
        self.families = tuple(families or FAMILIES)
        self.zoom = float(zoom or 2.0)

    def __len__(self) -> int:
        return len(self.files) if self.files is not None else len(self.seeds)

    def sample(self, i: int) -> TeleWideSample:
        if not 0 <= i < len(self):
            raise IndexError(i)
        if self.files is not None:
            return read_cached(self.files[i])
        seed = self.seeds[i]
        return make_sample(seed, family_for_seed(seed, self.families), self.hw, self.zoom)

    def __getitem__(self, i: int) -> dict:
        return sample_to_tensors(self.sample(i))
