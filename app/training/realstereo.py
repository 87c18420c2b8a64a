"""The real stereo development set (``../shared/realstereo``): its reader and its fixed scene split.

The folder holds rectified pairs with ground truth (KITTI 2012 street frames with sparse LiDAR, one
colour KITTI 2015 frame, Middlebury scenes with dense GT, a few synthetic frames), listed in its
``scenes.tsv``. Each pair becomes the paper's tele-wide sample with
:func:`app.training.datasets.from_stereo_pair`, as every other reader does.

The files are never copied into this repository; they are read from the folder a command names. The
split into train and validation is by *scene* and is fixed in ``configs/splits/realstereo.json``
(committed): a scene the folder holds at two sizes (Middlebury Teddy, Reindeer) is one scene and sits on
one side only. :func:`make_split` wrote that file and documents how; nothing re-draws it at run time.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.formats import read_pfm
from app.synth.sample import TeleWideSample

SPLIT_FILE = Path(__file__).resolve().parents[2] / "configs" / "splits" / "realstereo.json"
SPLITS = ("train", "val", "all")
SCENE_TABLE = "scenes.tsv"
# The kinds of scene the split balances and the reports break down by.
KINDS = ("kitti", "middlebury", "eth3d", "synthetic")
# The kinds of real photographs: every choice is cross-validated and reported on each of them.
REAL_KINDS = ("kitti", "middlebury", "eth3d")
# The terms of each kind's source (the folder's README and SOURCES.md); weights trained on a kind inherit them.
DATA_TERMS = {
    "kitti": "KITTI: CC BY-NC-SA 3.0, non-commercial",
    "middlebury": "Middlebury: free to use and publish, citing the dataset papers",
    "eth3d": "ETH3D: CC BY-NC-SA 4.0, non-commercial",
    "synthetic": "FlyingThings3D / TartanAir samples: research-use terms",
}


@dataclass(frozen=True)
class RealScene:
    """One row of ``scenes.tsv``: a folder with ``left.png``, ``right.png`` and its GT file."""

    name: str
    gt_file: str
    scale_divisor: float
    synthetic: bool

    @property
    def kind(self) -> str:
        if self.synthetic:
            return "synthetic"
        if self.name.startswith("kitti"):
            return "kitti"
        return "eth3d" if self.name.startswith("eth3d") else "middlebury"

    @property
    def group(self) -> str:
        """The physical scene, the unit a split or a cross-validation fold assigns whole: one scene at two
        sizes (``middeval3H_Teddy``, ``middlebury2003_teddy``: ``teddy``), its variants (``ArtL``,
        ``PlaytableP``), a Middlebury 2006 or 2001 family (``Baby1``-``Baby3``: ``baby``; ``barn1``/``barn2``)
        and the camera pairs of one ETH3D place (``delivery_area_1l`` ... ``_3s``: ``delivery_area``)."""
        return scene_group(self.name, self.kind)


def scene_group(name: str, kind: str) -> str:
    """The physical scene of a folder name (:attr:`RealScene.group`)."""
    if kind == "eth3d":
        return re.sub(r"_\d[ls]$", "", name.split("_", 1)[1])
    if kind != "middlebury":
        return name
    scene = re.sub(r"_(half|third|quarter)$", "", name.split("_", 1)[1].lower())
    # ArtL is Art with the left camera's name, PlaytableP Playtable badly rectified; a trailing number
    # counts the members of a family photographed alike (Baby1-3, Wood1-2, barn1-2)
    scene = {"artl": "art", "playtablep": "playtable"}.get(scene, scene)
    return re.sub(r"\d+$", "", scene)


def read_scene_table(root: str | Path) -> list[RealScene]:
    """The scenes of ``root/scenes.tsv``, in the table's order."""
    path = Path(root) / SCENE_TABLE
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: point realstereo:DIR at the real stereo folder "
                                "(for example ../shared/realstereo)")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    return [RealScene(r["scene"], r["gt_file"], float(r["scale_divisor"]), r.get("synthetic", "0") == "1")
            for r in rows]


def _read_gt(folder: Path, scene: RealScene) -> np.ndarray:
    """(H, W) float32 left disparity in pixels, NaN where there is none."""
    path = folder / scene.gt_file
    if path.suffix == ".pfm":
        d = read_pfm(path).astype(np.float32)
    else:
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise FileNotFoundError(f"cannot read {path}")
        if raw.ndim == 3:  # an 8-bit GT saved as RGB: every channel holds the same value
            raw = raw[..., 0]
        d = raw.astype(np.float32)
        d[raw == 0] = np.nan  # 0 = no ground truth, for both the uint8 and the KITTI uint16 files
        d /= scene.scale_divisor
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    return d


def read_real_scene(root: str | Path, scene: RealScene) -> TeleWideSample:
    """The tele-wide sample of one scene. Occlusion is the folder's ``mask_nonocc.png`` complement where
    it has one, else derived from dense GT; sparse LiDAR GT (KITTI) has it all False."""
    from app.synth.occlusion import occlusion_from_disparity
    from app.training.datasets import from_stereo_pair, read_rgb

    folder = Path(root) / scene.name
    d = _read_gt(folder, scene)
    mask = folder / "mask_nonocc.png"
    if mask.exists():
        m = cv2.imread(str(mask), cv2.IMREAD_GRAYSCALE)
        occlusion = (m < 128) & np.isfinite(d)
    elif scene.kind == "kitti":
        occlusion = None
    else:
        occlusion = occlusion_from_disparity(d)
    return from_stereo_pair(read_rgb(folder / "left.png"), read_rgb(folder / "right.png"), d, scene.name,
                            occlusion, {"dataset": "realstereo", "kind": scene.kind, "group": scene.group})


def load_split(path: str | Path = SPLIT_FILE) -> dict[str, list[str]]:
    """``{"train": [scene names], "val": [scene names]}`` of the committed split file."""
    raw = json.loads(Path(path).read_text())
    return {"train": list(raw["train"]), "val": list(raw["val"])}


def split_scenes(root: str | Path, split: str, kinds: tuple[str, ...] = KINDS,
                 split_file: str | Path = SPLIT_FILE) -> list[RealScene]:
    """The scenes of ``split`` (train, val or all) that the folder holds, of the given kinds, in table order.

    A scene of the folder that the split file does not list is an error: the split must be extended on
    purpose (:func:`make_split`), never by accident."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    scenes = read_scene_table(root)
    fixed = load_split(split_file)
    listed = set(fixed["train"]) | set(fixed["val"])
    unlisted = [s.name for s in scenes if s.name not in listed]
    if unlisted:
        raise ValueError(f"{len(unlisted)} scene(s) of {root} are in no split of {split_file}, e.g. "
                         f"{unlisted[0]}; extend the split file first")
    wanted = listed if split == "all" else set(fixed[split])
    return [s for s in scenes if s.name in wanted and s.kind in kinds]


def fold_split(root: str | Path, fold: int, keep_in_train: Iterable[str] = ()) -> dict[str, list[str]]:
    """Fold ``fold`` of the cross-validation as a split: ``val`` holds the real scenes of that fold of every
    kind, dealt by physical scene exactly as the scorer deals them
    (:func:`app.evaluation.cross_validation.assign_folds`), and ``train`` everything else of the folder.

    ``keep_in_train`` names scenes that go to ``train`` whatever their fold: the training scenes of the
    model a run is fine-tuned from, which are no held-out test of it (KITTI's train split for the street
    networks). Scenes of no real kind (the synthetic frames) always train."""
    from app.evaluation.cross_validation import assign_folds

    scenes = read_scene_table(root)
    real = [s for s in scenes if s.kind in REAL_KINDS]
    fold_of = assign_folds(real)
    kept = set(keep_in_train)
    val = [s.name for s in real if fold_of[f"{s.kind}/{s.group}"] == fold and s.name not in kept]
    if not val:
        raise ValueError(f"fold {fold} holds no scene of {root} (the folds per kind: 0..k-1)")
    held = set(val)
    return {"train": [s.name for s in scenes if s.name not in held], "val": val}


def iter_realstereo(root: str | Path, split: str = "val", kinds: tuple[str, ...] = KINDS) -> Iterator[TeleWideSample]:
    """The tele-wide samples of one split of the real stereo folder."""
    for scene in split_scenes(root, split, kinds):
        yield read_real_scene(root, scene)


def make_split(root: str | Path, n_val_kitti: int = 30, val_middlebury: tuple[str, ...] = (
        "cones", "art", "laundry", "wood"), seed: int = 12, first_rows: int = 171) -> dict[str, list[str]]:
    """How ``configs/splits/realstereo.json`` was first drawn, from the folder as it was on 17 December (the
    first ``first_rows`` rows of its table): ``n_val_kitti`` KITTI 2012 frames by a seeded permutation, the
    named Middlebury scenes (every size of each), and the colour KITTI 2015 frame go to validation; everything
    else, the synthetic frames included, to training. :func:`extend_split` adds the scenes that came later;
    the committed file is ``extend_split(root, make_split(root))``."""
    scenes = read_scene_table(root)[:first_rows]
    kitti = sorted(s.name for s in scenes if s.name.startswith("kitti2012"))
    rng = np.random.default_rng(seed)
    val = set(np.asarray(kitti)[np.sort(rng.permutation(len(kitti))[:n_val_kitti])].tolist())
    val |= {s.name for s in scenes if s.kind == "middlebury" and s.group in val_middlebury}
    val |= {s.name for s in scenes if s.name.startswith("kitti2015")}
    return {"train": [s.name for s in scenes if s.name not in val], "val": [s.name for s in scenes if s.name in val]}


def extend_split(root: str | Path, split: dict[str, list[str]], val_share: float = 0.25,
                 seed: int = 21) -> dict[str, list[str]]:
    """The split with the folder's scenes that it does not list yet (21 December: 27 rooms, 17 ETH3D pairs).
    A new scene whose physical scene (:attr:`RealScene.group`) is already on one side joins that side; the
    new groups of each kind are drawn in a seeded order and validate until they hold ``val_share`` of the
    kind's new scenes. The scenes already listed keep their side, so figures on the old split stay comparable."""
    scenes = read_scene_table(root)
    side = {name: "train" for name in split["train"]} | {name: "val" for name in split["val"]}
    group_side: dict[tuple[str, str], str] = {}
    for s in scenes:
        if s.name in side:
            group_side.setdefault((s.kind, s.group), side[s.name])
            if group_side[(s.kind, s.group)] != side[s.name]:
                raise ValueError(f"{s.group} ({s.kind}) is on both sides of the split")
    new = [s for s in scenes if s.name not in side]
    rng = np.random.default_rng(seed)
    for kind in KINDS:
        fresh = sorted({s.group for s in new if s.kind == kind and (kind, s.group) not in group_side})
        size = {g: sum(s.group == g for s in new if s.kind == kind) for g in fresh}
        held = 0
        for i in rng.permutation(len(fresh)):
            g = fresh[i]
            # groups differ in size (an ETH3D place holds 1 to 6 pairs): count the scenes, not the groups
            group_side[(kind, g)] = "val" if held < val_share * sum(size.values()) else "train"
            held += size[g] if group_side[(kind, g)] == "val" else 0
    for s in new:
        side[s.name] = group_side[(s.kind, s.group)]
    return {k: [s.name for s in scenes if side.get(s.name) == k] for k in ("train", "val")}


def weights_licence(kinds: set[str] | list[str]) -> str:
    """The licence of weights trained on scenes of ``kinds``: KITTI's non-commercial share-alike terms
    carry over to anything trained on it, and the other sources' terms are listed beside it."""
    terms = "; ".join(DATA_TERMS[k] for k in KINDS if k in set(kinds))
    if "kitti" in set(kinds):
        return f"CC BY-NC-SA 3.0, non-commercial use only: inherited from the KITTI training data ({terms})"
    return f"terms of the training data: {terms}"
