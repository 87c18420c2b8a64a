"""The training configuration: one frozen dataclass, loaded from YAML. The trainer reads nothing else."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

RENDERS = ("native", "full")   # how prepared samples are rendered: app.training.prepared.Rendering
SOURCES = ("synthetic", "realstereo")  # where training scenes come from: app.training.prepared


@dataclass(frozen=True)
class DataConfig:
    """Synthetic tele-wide data. ``cache_dir`` holds prepared samples (see app.training.prepared);
    ``n_train``/``n_val`` count samples; validation seeds never overlap training seeds.

    ``render: native`` renders every sample at ``hw``. ``render: full`` renders at the family's full size
    and resizes to the working width, as the service does; ``hw`` is then the training crop (its width the
    working width), and validation runs on whole samples.

    ``exclude_families`` leaves a cache's samples of those families out of training (validation keeps
    them all, so arms stay comparable): the data ablation of one family without a cache of its own.
    ``camera_effects: false`` renders with ideal sensors (the camera-randomisation ablation).

    ``source: realstereo`` trains on the real stereo folder ``root`` instead (``../shared/realstereo``): its
    fixed train and val splits (``configs/splits/realstereo.json``) replace ``n_train``/``n_val``, each pair
    is prepared at full size and resized to the working width like ``render: full``, and ``kind_repeat``
    lists each training scene of a kind that many times per epoch (Middlebury has 8 rooms to KITTI's
    124 streets). ``gray_prob`` turns that share of training images grey (KITTI 2012 is grey, users send
    colour: one model must serve both).

    ``flip_prob`` mirrors that share of training crops left to right, every map and the tele rect with
    them; ``jitter`` j scales each training image's brightness by a factor in [1 - j, 1 + j] and raises it
    to a gamma in [1 / (1 + j), 1 + j]. Both exist because a real split is small (136 pairs): without them
    the network sees each street exactly as it was, once per epoch. A mirror swaps which camera is on the
    left, so it is refused for MT-TW-SMNet, whose stereo branch matches the two; the completion networks
    see wide-frame maps only.

    ``split_file`` replaces the committed split (a JSON of ``train`` and ``val`` scene names): a
    cross-validation fold's (:func:`app.training.realstereo.fold_split`). ``lend_cache`` names a prepared
    cache whose samples of the same scenes are linked instead of computed again, with its settings: every
    fold re-deals the scenes of one cache."""

    source: str = "synthetic"
    root: str = ""
    kind_repeat: dict[str, int] = field(default_factory=dict)
    gray_prob: float = 0.0
    flip_prob: float = 0.0
    jitter: float = 0.0
    cache_dir: str = "data/prepared"
    families: tuple[str, ...] = ("street", "indoor", "layers")
    hw: tuple[int, int] = (128, 384)
    render: str = "native"
    exclude_families: tuple[str, ...] = ()
    camera_effects: bool = True
    zoom: float = 2.0
    n_train: int = 2000
    n_val: int = 48
    split_file: str = ""
    lend_cache: str = ""


@dataclass(frozen=True)
class LossConfig:
    """kind: 'huber' (the paper: Huber, delta 1) or 'huber_d1' (Huber plus the smooth D1 surrogate).
    ``d1_weight`` weighs the surrogate; ``side_weight`` is the paper's alpha for MT-TW-SMNet;
    ``full_size_px`` takes Huber's delta and D1's threshold in full-size pixels, as the metric does."""

    kind: str = "huber"
    d1_weight: float = 1.0
    side_weight: float = 1.0
    full_size_px: bool = False   # measure the loss in the full-size photo's pixels (see losses.output_loss)


@dataclass(frozen=True)
class TrainConfig:
    name: str                                  # the model_store name, e.g. "rgbd-shg-sidenet"
    architecture: str                          # a key of app.nets.registry.NETWORKS
    profile: str = "lite"
    overrides: dict[str, Any] = field(default_factory=dict)  # merged into the profile's config dict
    init: str = "scratch"                      # 'imagenet': start the image encoder from ImageNet weights
    init_from: str = ""                        # a model_store version folder to fine-tune from (all weights)
    version: str = "0.1.0"
    run_dir: str = "runs/rgbd"
    store: str = "model_store"
    seed: int = 0
    steps: int = 4000
    batch_size: int = 4
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    grad_clip: float = 1.0
    val_every: int = 250
    log_every: int = 25
    threads: int = 2
    device: str = "auto"                       # auto -> cuda when present, else cpu
    work_width: int = 384                      # the deployed Preprocessing.work_width (= data width)
    sparse_source: str = "gt"                  # rgbd: sample the centre from 'gt' (paper) or 'sgbm'
    surround_sample_prob: float = 0.0          # rgbd: chance a sample also gets 12 % surround samples
    upstream: dict[str, str] = field(default_factory=dict)   # shg-fusion: model_store names of its inputs
    stereo_source: str = "learned"             # shg-fusion: MT-TW-SMNet's map, SGBM's completion or 'mixed'
    # what validation scores: the network's 'output' over the whole image, or the 'decision' the pipeline
    # makes from it (SGBM where it matched inside the tele FOV, the output elsewhere: rgbd_ds and full)
    validate_as: str = "output"
    # which validation D1 chooses the exported checkpoint: "mean" over the kinds, or one kind's (e.g.
    # "kitti" for a model that serves street scenes only)
    select_on: str = "mean"
    # parameter-name prefixes that keep their initial weights (e.g. "features.encoder": an ImageNet encoder
    # fine-tuned on a few hundred real frames forgets what made it general); their BatchNorm statistics
    # stay frozen too
    freeze: tuple[str, ...] = ()
    # rgbd: the scene scale (SGBM's median in the tele FOV, working px) the disparity inputs are normalised
    # to, per sample, and the output brought back from (app.fusion.scale); recorded in the exported
    # Preprocessing so that the pipeline does the same. None: inputs as measured
    scale_reference_px: float | None = None
    # which weights go to the store: "best", the checkpoint the validation chooses (exported each time it
    # improves), or "last", the final step's, once when the run ends: a cross-validation fold's, whose
    # validation scenes are the held-out fold and must not choose (its figures are in the run's val.jsonl)
    export: str = "best"
    data: DataConfig = field(default_factory=DataConfig)
    loss: LossConfig = field(default_factory=LossConfig)

    def __post_init__(self) -> None:
        for name, allowed in (("init", ("scratch", "imagenet")), ("sparse_source", ("gt", "sgbm")),
                              ("stereo_source", ("learned", "classical", "mixed")),
                              ("validate_as", ("output", "decision")), ("export", ("best", "last"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"TrainConfig.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.scale_reference_px is not None and not (
                self.scale_reference_px > 0 and self.architecture == "rgbd-shg-sidenet"):
            raise ValueError("scale_reference_px must be > 0 and is for rgbd-shg-sidenet only (its sparse samples "
                             f"and prior are the disparity inputs), got {self.scale_reference_px!r}")
        if self.data.render not in RENDERS:
            raise ValueError(f"data.render must be one of {RENDERS}, got {self.data.render!r}")
        if self.data.source not in SOURCES:
            raise ValueError(f"data.source must be one of {SOURCES}, got {self.data.source!r}")
        if self.data.source == "realstereo" and not self.data.root:
            raise ValueError("data.source realstereo needs data.root, the real stereo folder")
        if not 0 <= self.data.gray_prob <= 1:
            raise ValueError(f"data.gray_prob must be in [0, 1], got {self.data.gray_prob}")
        if not 0 <= self.data.flip_prob <= 1:
            raise ValueError(f"data.flip_prob must be in [0, 1], got {self.data.flip_prob}")
        if not 0 <= self.data.jitter < 1:
            raise ValueError(f"data.jitter must be in [0, 1), got {self.data.jitter}")
        if self.data.flip_prob > 0 and self.architecture == "mt-tw-smnet":
            raise ValueError("data.flip_prob mirrors the pair, which swaps the cameras: not for MT-TW-SMNet's stereo")
        if self.data.render == "full" and self.data.hw[1] != self.work_width:
            raise ValueError(f"with render: full, data.hw is the training crop and its width must be the working "
                             f"width {self.work_width}, got {self.data.hw[1]}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _build(cls, raw: dict[str, Any]):
    known = {f.name: f for f in fields(cls)}
    unknown = set(raw) - set(known)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys: {sorted(unknown)}")
    kwargs = {}
    for k, v in raw.items():
        if k == "data":
            v = _build(DataConfig, v)
        elif k == "loss":
            v = _build(LossConfig, v)
        elif k in ("families", "hw", "exclude_families", "freeze") and isinstance(v, list):
            v = tuple(v)
        kwargs[k] = v
    return cls(**kwargs)


def load_train_config(path: str | Path) -> TrainConfig:
    raw = yaml.safe_load(Path(path).read_text()) or {}
    return _build(TrainConfig, raw)
