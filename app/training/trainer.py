"""One trainer for every network: config in, checkpoints and a model_store entry out.

Exact resume: the data order and every random draw are functions of (seed, step), so a run resumed
from ``last.pt`` continues with exactly the batches it would have seen. Checkpoints are plain state
dicts, loaded with ``torch.load(weights_only=True)``. The best checkpoint by validation D1 (not by loss:
a smooth loss rewards a blurry average, D1 rewards being right on part of the image) is written to the
model store in the format the service loads unchanged.
"""

from __future__ import annotations

import csv
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from app.fusion.scale import scale_floor
from app.inference.model_store import Preprocessing, latest_versions, load_network, save_model
from app.nets.efficientnet_lite import PRETRAINED_SOURCE
from app.nets.registry import build_network, network_config
from app.training import losses
from app.training.config import TrainConfig
from app.training.prepared import (check_cache_config, load_prepared, prepare_data, real_split_file,
                                  real_split_sizes, sample_path)
from app.training.tasks import TASKS, StepOutput

VAL_LOG = "val.jsonl"  # in the run folder: one line of validation figures per validation


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class PreparedDataset:
    """Prepared samples of one split as batches of tensors, indexed deterministically.

    Each sample is padded at the bottom and right to the network's input multiple, as the predictor pads
    (edge values; no ground truth in the padding). Samples of a ``full`` render differ in height, so a
    training batch crops each to one shape (:meth:`batch` with ``crop_hw``); validation reads whole ones.
    """

    def __init__(self, cache_dir: Path, split: str, n: int, maxdisp: int, multiple: int = 1,
                 exclude_families: tuple[str, ...] = (), kind_repeat: dict[str, int] | None = None,
                 gray_prob: float = 0.0, flip_prob: float = 0.0, jitter: float = 0.0) -> None:
        self.cache_dir = Path(cache_dir)
        self.paths = [sample_path(cache_dir, split, i) for i in range(n)]
        missing = [p for p in self.paths if not p.exists()]
        if missing:
            raise FileNotFoundError(f"{len(missing)} prepared samples missing, e.g. {missing[0]}")
        if exclude_families:
            self.paths = [p for p in self.paths if str(_field(p, "family")) not in exclude_families]
            if not self.paths:
                raise ValueError(f"no samples of {split} are left after excluding {list(exclude_families)}")
        # a real sample's kind (kitti, middlebury, synthetic); synthetic caches have none
        self.kinds = [str(_field(p, "kind")) if "kind" in _members(p) else "" for p in self.paths]
        if kind_repeat:
            pairs = [(p, k) for p, k in zip(self.paths, self.kinds) for _ in range(int(kind_repeat.get(k, 1)))]
            self.paths, self.kinds = [p for p, _ in pairs], [k for _, k in pairs]
        self.gray_prob = float(gray_prob)
        self.flip_prob = float(flip_prob)
        self.jitter = float(jitter)
        self.maxdisp = maxdisp
        self.multiple = max(1, int(multiple))
        self._cache: dict[int, dict[str, torch.Tensor]] = {}

    def __len__(self) -> int:
        return len(self.paths)

    def measured_scales(self) -> list[float]:
        """Each distinct sample's measured scale: SGBM's median disparity in the tele FOV, in the prepared
        (working) px (:func:`app.fusion.scale.measured_scale`'s statistic); NaN where SGBM has none."""
        out = []
        for path in dict.fromkeys(self.paths):
            z = load_prepared(path)
            x0, y0, x1, y1 = z["tele_rect"]
            fov = z["sgbm"][y0:y1, x0:x1]
            fov = fov[np.isfinite(fov) & (fov > 0)]
            out.append(float(np.median(fov)) if fov.size else float("nan"))
        return out

    def item(self, i: int) -> dict[str, torch.Tensor]:
        path = self.paths[i]
        if path not in self._cache:  # a few thousand small samples fit in memory; decode each once
            z = load_prepared(path)
            gt = z["disparity"]
            valid = np.isfinite(gt) & (gt > 0) & (gt < self.maxdisp)
            sgbm = z["sgbm"]
            x0, y0, x1, y1 = z["tele_rect"]
            tele_mask = np.zeros(gt.shape, bool)
            tele_mask[y0:y1, x0:x1] = True
            h, w = gt.shape
            pad = ((0, (-h) % self.multiple), (0, (-w) % self.multiple))

            def edge(a: np.ndarray) -> np.ndarray:
                return np.pad(a, pad + ((0, 0),) * (a.ndim - 2), mode="edge")

            def none(a: np.ndarray) -> np.ndarray:
                return np.pad(a, pad)

            self._cache[path] = {
                "wide": torch.from_numpy(edge(z["wide"])).permute(2, 0, 1).contiguous(),
                "tele_w": torch.from_numpy(edge(z["tele_w"])).permute(2, 0, 1).contiguous(),
                "disparity": torch.from_numpy(none(np.where(valid, gt, 0).astype(np.float32))),
                "valid": torch.from_numpy(none(valid)),
                "sgbm": torch.from_numpy(none(np.nan_to_num(sgbm, nan=0.0).astype(np.float32))),
                "sgbm_valid": torch.from_numpy(none(np.isfinite(sgbm))),
                "completion": torch.from_numpy(edge(np.nan_to_num(z["completion"], nan=0.0).astype(np.float32))),
                "tele_mask": torch.from_numpy(none(tele_mask)),
                "tele_rect": torch.tensor([x0, y0, x1, y1], dtype=torch.int64),
                # wide px of the full-size image per px here: real samples record their width; the synthetic
                # tele is rendered with the wide image's full pixel count (make_sample's default), so its
                # tele_hw is the full wide size; 1 for a native render
                "wide_px": torch.tensor(float(z["full_w"] if "full_w" in z else z["tele_hw"][1]) / w,
                                        dtype=torch.float32),
            }
        return self._cache[path]

    def batch(self, indices, device: torch.device, crop_hw: tuple[int, int] | None = None,
              rng: np.random.Generator | None = None) -> dict[str, torch.Tensor]:
        items = [self.item(int(i)) for i in indices]
        rng = rng or np.random.default_rng(0)
        if crop_hw is not None:
            items = [_crop(it, crop_hw, rng) for it in items]
        if self.gray_prob > 0:
            items = [dict(it, wide=_grey(it["wide"]), tele_w=_grey(it["tele_w"])) if rng.random() < self.gray_prob
                     else it for it in items]
        if self.flip_prob > 0:
            items = [_mirror(it) if rng.random() < self.flip_prob else it for it in items]
        out = {k: torch.stack([it[k] for it in items]).to(device) for k in items[0]}
        out["wide"] = out["wide"].float() / 255.0
        out["tele_w"] = out["tele_w"].float() / 255.0
        if self.jitter > 0:
            out["wide"], out["tele_w"] = _photometric(out["wide"], out["tele_w"], self.jitter, rng)
        return out


def _grey(image: torch.Tensor) -> torch.Tensor:
    """A (3, H, W) uint8 RGB image as grey in all three channels, with OpenCV's RGB2GRAY weights (a KITTI
    2012 frame read as RGB)."""
    w = torch.tensor([0.299, 0.587, 0.114]).view(3, 1, 1)
    g = (image.float() * w).sum(0, keepdim=True).round().clamp(0, 255).to(image.dtype)
    return g.expand(3, -1, -1).contiguous()


def _mirror(item: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """An item mirrored left to right: every map, and the tele rect with them (x -> W - x)."""
    out = {k: v.flip(-1) if v.dim() >= 2 else v for k, v in item.items()}
    W = item["disparity"].shape[-1]
    x0, y0, x1, y1 = item["tele_rect"].tolist()
    out["tele_rect"] = torch.tensor([W - x1, y0, W - x0, y1], dtype=torch.int64)
    return out


def _photometric(wide: torch.Tensor, tele_w: torch.Tensor, strength: float,
                 rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 3, H, W) images in [0, 1] with one random brightness gain and gamma per sample, the same for
    both cameras of a pair (see DataConfig.jitter)."""
    b = wide.shape[0]
    gain = torch.from_numpy(rng.uniform(1 - strength, 1 + strength, b).astype(np.float32)).view(b, 1, 1, 1)
    gamma = torch.from_numpy(np.exp(rng.uniform(-1, 1, b) * np.log1p(strength)).astype(np.float32)).view(b, 1, 1, 1)

    def apply(x: torch.Tensor) -> torch.Tensor:
        return (x.clamp(0, 1) ** gamma.to(x.device) * gain.to(x.device)).clamp(0, 1)

    return apply(wide), apply(tele_w)


def _members(path: Path) -> list[str]:
    with np.load(path, allow_pickle=False) as z:
        return list(z.files)


def _field(path: Path, key: str) -> np.ndarray:
    with np.load(path, allow_pickle=False) as z:  # an npz member is decoded only when read
        return z[key]


def _crop(item: dict[str, torch.Tensor], hw: tuple[int, int], rng: np.random.Generator) -> dict[str, torch.Tensor]:
    """A random ``hw`` window of a prepared item (the item itself when it has that shape). Items smaller
    than the window are a configuration error: the crop must fit the shortest sample of the cache."""
    H, W = item["disparity"].shape
    h, w = int(hw[0]), int(hw[1])
    if (H, W) == (h, w):
        return item
    if H < h or W < w:
        raise ValueError(f"a prepared sample of {H}x{W} (padded) is smaller than the training crop {h}x{w}; "
                         "lower data.hw")
    y, x = int(rng.integers(0, H - h + 1)), int(rng.integers(0, W - w + 1))
    out = {k: v[..., y:y + h, x:x + w] for k, v in item.items() if v.dim() >= 2}
    out["wide_px"] = item["wide_px"]
    x0, y0, x1, y1 = item["tele_rect"].tolist()
    out["tele_rect"] = torch.tensor([min(max(x0 - x, 0), w), min(max(y0 - y, 0), h),
                                     min(max(x1 - x, 0), w), min(max(y1 - y, 0), h)], dtype=torch.int64)
    return out


def freeze(net: torch.nn.Module, prefixes: tuple[str, ...]) -> int:
    """Stop training the parameters whose names start with one of ``prefixes`` and the running statistics
    of the BatchNorm layers under them (momentum 0: train-mode batches no longer move them). Returns the
    number of frozen parameters; a prefix that matches nothing is an error, not a silent no-op."""
    frozen = 0
    for prefix in prefixes:
        matched = [p for name, p in net.named_parameters() if name.startswith(prefix)]
        if not matched:
            raise ValueError(f"freeze: no parameter of {type(net).__name__} starts with {prefix!r}")
        for p in matched:
            p.requires_grad_(False)
            frozen += p.numel()
        for name, module in net.named_modules():
            if name.startswith(prefix) and isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
                module.momentum = 0.0
    return frozen


def batch_indices(seed: int, step: int, batch_size: int, n: int) -> np.ndarray:
    """The sample indices of ``step``: epochs are seeded permutations, so any step can be recomputed."""
    per_epoch = max(1, n // batch_size)
    epoch, k = divmod(step, per_epoch)
    perm = np.random.default_rng([seed, epoch]).permutation(n)
    return perm[k * batch_size:(k + 1) * batch_size]


def lr_at(cfg: TrainConfig, step: int) -> float:
    """Linear warm-up, then cosine decay to 5 % of the peak."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(1.0, t))))


def step_loss(cfg: TrainConfig, out: StepOutput, batch: dict[str, torch.Tensor], maxdisp: int) -> torch.Tensor:
    """The main output's loss, plus alpha times the SIDE branch's for MT-TW-SMNet (paper Eq. 5)."""
    gt, valid = batch["disparity"], batch["valid"]
    kw = {"maxdisp": maxdisp, "kind": cfg.loss.kind, "d1_weight": cfg.loss.d1_weight,
          "scale": batch["wide_px"].view(-1, 1, 1) if cfg.loss.full_size_px else None}
    loss = losses.output_loss(out.main, gt, valid, **kw)
    if out.extra is not None:
        loss = loss + cfg.loss.side_weight * losses.output_loss(out.extra, gt, valid, **kw)
    return loss


@torch.no_grad()
def validate(task, data: PreparedDataset, device: torch.device, seed: int,
             validate_as: str = "output") -> dict[str, float]:
    """Pixel-weighted D1 and EPE of the main output over the validation split, plus the same for the
    classical completion (the bar a correction model has to clear). Real samples are pooled per kind and
    the kinds averaged. ``validate_as="decision"`` scores the pipeline's decision selection instead of the
    bare output: SGBM inside the tele FOV (its holes closed by row, as the pipeline closes them), the
    network everywhere else.

    Errors are measured in pixels of the full-size wide image, as the evaluation measures them: D1's
    3-pixel tolerance taken on a working grid 3x smaller than the photo would be a 9-pixel tolerance on
    the photo (it made a native 160x384 validation read 15 points better than the same model measured
    through the pipeline)."""
    task.net.eval()
    # the cached completion closes the tele FOV's holes by row when its settings say so (centre_holes: row
    # or background, the pipeline's decision closing them as its completion does)
    closing = check_cache_config(data.cache_dir)["completion"].get("centre_holes")
    row_closed = validate_as == "decision" and closing in ("row", "background", "background_column")
    counts: dict[str, np.ndarray] = {}  # kind -> [wrong, wrong_prior, err_sum, total]
    gen = torch.Generator().manual_seed(seed)
    for i in range(len(data)):
        b = data.batch([i], device)
        pred = task(b, gen).main.disparity
        if validate_as == "decision":  # what rgbd_ds and full answer (the pipeline's decision_centre):
            # inside the tele FOV SGBM with its holes closed by row, which the cached completion is there;
            # outside it SGBM's matches in the band right of the FOV, where the cache has them
            matched = torch.where(b["sgbm_valid"], b["sgbm"], pred)
            pred = torch.where(b["tele_mask"], b["completion"] if row_closed else matched, matched)
        k = b["wide_px"].view(-1, 1, 1)
        gt, valid = b["disparity"] * k, b["valid"]
        c = counts.setdefault(data.kinds[i], np.zeros(4))
        for est, col in ((pred * k, 0), (b["completion"] * k, 1)):
            e = (est - gt).abs()
            c[col] += int(((e > 3) & (e > 0.05 * gt) & valid).sum())
            if col == 0:
                c[2] += float(e[valid].sum())
        c[3] += int(valid.sum())
    task.net.train()
    # real data: the mean over kinds, so KITTI's many frames do not outvote the rooms (as the tuner scores)
    per = {kind: c[:3] / max(1, c[3]) for kind, c in counts.items()}
    mean = np.mean(list(per.values()), axis=0)
    out = {"val_d1": float(mean[0]), "val_epe": float(mean[2]), "val_d1_completion": float(mean[1])}
    if len(per) > 1:
        out.update({f"val_d1_{kind}": float(v[0]) for kind, v in per.items()})
        out.update({f"val_d1_completion_{kind}": float(v[1]) for kind, v in per.items()})
    return out


def _augmentation(d) -> str:
    parts = ([f"{d.flip_prob:.0%} mirrored"] if d.flip_prob else []) + ([f"brightness/gamma jitter {d.jitter}"]
                                                                        if d.jitter else [])
    return "".join(", " + p for p in parts)


def describe_data(cfg: TrainConfig) -> str:
    """The training data in one line, for the manifest."""
    d = cfg.data
    if d.source == "realstereo":
        repeat = f", repeated per epoch {dict(d.kind_repeat)}" if d.kind_repeat else ""
        split = d.split_file or "configs/splits/realstereo.json"
        return (f"real stereo pairs of {d.root} ({split}), train split{repeat}; at full size, "
                f"resized to width {cfg.work_width}, crops {d.hw[0]}x{d.hw[1]}, {d.gray_prob:.0%} of images grey{_augmentation(d)}; "
                + ("checkpoint chosen on the val split" if cfg.export == "best" else
                   "the last step's weights, chosen by no validation"))
    size = (f"rendered at full size, resized to width {cfg.work_width}, crops {d.hw[0]}x{d.hw[1]}"
            if d.render == "full" else f"{d.hw[0]}x{d.hw[1]}")
    without = f", training without {list(d.exclude_families)}" if d.exclude_families else ""
    return (f"synthetic tele-wide scenes, families {list(d.families)}, {size}{without}, zoom {d.zoom}; "
            f"train split samples 0..{d.n_train - 1}, val 0..{d.n_val - 1} (app.synth.split_seeds)")


def data_provenance(cfg: TrainConfig, train_data: PreparedDataset) -> dict:
    """What a model card records about its training data: for real data the training scenes by name and the
    licence the weights inherit from them; synthetic scenes are ours (Apache-2.0)."""
    if cfg.data.source != "realstereo":
        return {"training": {}, "licence": "Apache-2.0"}
    from app.training.realstereo import split_scenes, weights_licence

    split_file = real_split_file(cfg.data)
    scenes = split_scenes(cfg.data.root, "train", split_file=split_file)
    # a kind repeated 0 times is not trained on; the licence keeps every kind of the split, since a run that
    # leaves one out is a fine-tune of a model that saw it (its card names its own scenes)
    trained = [s for s in scenes if cfg.data.kind_repeat.get(s.kind, 1) > 0]
    return {"training": {"scenes": [s.name for s in trained],
                         "validation_scenes": [s.name for s in split_scenes(cfg.data.root, "val", split_file=split_file)]},
            "licence": weights_licence({s.kind for s in scenes})}


def _reads_completion(cfg: TrainConfig, net_cfg: dict) -> bool:
    """Whether the network is fed the classical completion (its prior channel, or SHG-Fusion's stereo
    input with the classical or mixed source), so its manifest must record the completion settings."""
    return bool(net_cfg.get("prior_channel")) or (cfg.architecture == "shg-fusion" and cfg.stereo_source != "learned")


def _load_upstream(cfg: TrainConfig, device: torch.device) -> dict[str, torch.nn.Module]:
    out = {}
    versions = latest_versions(Path(cfg.store))
    for role, name in cfg.upstream.items():
        if name not in versions:
            raise FileNotFoundError(f"upstream model {name!r} is not in {cfg.store}; train it first")
        net, _ = load_network(versions[name])
        out[role] = net.to(device).eval()
    return out


def train(cfg: TrainConfig, resume: bool = False, max_minutes: float | None = None,
          config_path: str | None = None) -> Path:
    torch.set_num_threads(cfg.threads)
    device = pick_device(cfg.device)
    run = Path(cfg.run_dir)
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))

    d = cfg.data
    prepare_data(cfg)
    net_cfg = network_config(cfg.architecture, cfg.profile).to_dict()
    net_cfg.update(cfg.overrides)
    torch.manual_seed(cfg.seed)
    ckpt = run / "last.pt"
    resuming = resume and ckpt.exists()
    net = build_network(cfg.architecture, net_cfg)
    if cfg.init == "imagenet" and not resuming and not cfg.init_from:  # a checkpoint holds the trained weights
        net.init_pretrained()
    if cfg.init_from and not resuming:  # fine-tuning: the same architecture, every weight from the store
        source, _ = load_network(Path(cfg.init_from))
        net.load_state_dict(source.state_dict())
    net = net.to(device).train()
    freeze(net, cfg.freeze)
    maxdisp, multiple = int(net.cfg.maxdisp), int(net.cfg.input_multiple)
    n_train, n_val = real_split_sizes(cfg) if d.source == "realstereo" else (d.n_train, d.n_val)
    train_data = PreparedDataset(Path(d.cache_dir), "train", n_train, maxdisp, multiple, d.exclude_families,
                                 d.kind_repeat, d.gray_prob, d.flip_prob, d.jitter)
    val_data = PreparedDataset(Path(d.cache_dir), "val", n_val, maxdisp, multiple)
    crop_hw = tuple(d.hw) if d.render == "full" else None
    task = TASKS[cfg.architecture](cfg, net, _load_upstream(cfg, device))
    trainable = [p for p in net.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(trainable, lr=cfg.lr, weight_decay=cfg.weight_decay)

    step, best, elapsed = 0, {"val_d1": float("inf")}, 0.0
    if resuming:
        state = torch.load(ckpt, map_location=device, weights_only=True)
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optim"])
        step, best, elapsed = int(state["step"]), json.loads(state["best"]), float(state["elapsed_s"])
        print(f"resumed {run} at step {step} (best val D1 {best.get('val_d1', float('inf')):.4f})")

    log_path = run / "log.csv"
    new_log = not log_path.exists() or not resume
    if new_log:
        (run / VAL_LOG).unlink(missing_ok=True)
    log_f = open(log_path, "w" if new_log else "a", newline="")
    log = csv.writer(log_f)
    if new_log:
        log.writerow(["step", "loss", "lr", "val_d1", "val_epe", "val_d1_completion", "elapsed_s"])

    def save_checkpoint() -> None:
        tmp = run / "last.pt.tmp"
        torch.save({"model": net.state_dict(), "optim": opt.state_dict(), "step": step,
                    "best": json.dumps(best), "elapsed_s": elapsed}, tmp)
        tmp.replace(ckpt)

    provenance = data_provenance(cfg, train_data)
    # a network fed measured disparities learns their range: auto keeps it off scenes below that range; an
    # anchored one sees every scene at its reference scale, so it has no such range
    fed_disparities = (cfg.architecture != "mt-tw-smnet" and cfg.data.source == "realstereo"
                       and cfg.scale_reference_px is None)

    def record(val: dict[str, float]) -> None:
        # every validation's figures, per kind too: a cross-validation fold's learning curve on held-out scenes
        with open(run / VAL_LOG, "a") as f:
            f.write(json.dumps({"step": step, **val}) + "\n")

    def export(metrics: dict[str, float]) -> None:
        save_model(Path(cfg.store), cfg.name, cfg.version, net, cfg.architecture, cfg.profile, net_cfg,
                   Preprocessing(cfg.work_width, maxdisp, multiple, prior_completion=(
                       check_cache_config(Path(d.cache_dir))["completion"] if _reads_completion(cfg, net_cfg) else None),
                       scale_reference_px=cfg.scale_reference_px,
                       min_scale_px=scale_floor(train_data.measured_scales()) if fed_disparities else None),
                   training={"data": describe_data(cfg),
                             "steps": step, "batch_size": cfg.batch_size, "lr": cfg.lr, "loss": cfg.loss.kind,
                             "sparse_source": cfg.sparse_source, "seed": cfg.seed,
                             "init": (f"fine-tuned from {cfg.init_from}" if cfg.init_from else
                                      PRETRAINED_SOURCE if cfg.init == "imagenet" else "random"),
                             "command": f"python -m app train --config {config_path or '<config.yaml>'} --resume",
                             "hardware": f"{platform.machine()} {device.type}, {cfg.threads} threads",
                             "train_minutes": round(elapsed / 60, 1), **provenance["training"]},
                   metrics={k: round(v, 4) for k, v in metrics.items()}, licence=provenance["licence"])

    t_start = time.time() - elapsed
    key = "val_d1" if cfg.select_on == "mean" else f"val_d1_{cfg.select_on}"
    if cfg.init_from and step == 0:  # the starting point is a candidate: fine-tuning may only make it worse
        val = validate(task, val_data, device, cfg.seed, cfg.validate_as)
        print("step 0 (the fine-tuning start): " + ", ".join(f"{k} {v:.4f}" for k, v in val.items()))
        record(val)
        best = dict(val, step=0)
        if cfg.export == "best":
            export(val)
    last_val: dict[str, float] = {}
    bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.name}", unit="step", file=sys.stdout)
    running = []
    while step < cfg.steps:
        for g in opt.param_groups:
            g["lr"] = lr_at(cfg, step)
        gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + step)
        batch = train_data.batch(batch_indices(cfg.seed, step, cfg.batch_size, len(train_data)), device, crop_hw,
                                 np.random.default_rng([cfg.seed, step, 1]))
        out = task(batch, gen)
        loss = step_loss(cfg, out, batch, maxdisp)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        step += 1
        elapsed = time.time() - t_start
        running.append(float(loss.detach()))
        bar.update()
        val = {}
        if step % cfg.val_every == 0 or step == cfg.steps:
            val = last_val = validate(task, val_data, device, cfg.seed, cfg.validate_as)
            tqdm.write(f"step {step}: " + ", ".join(f"{k} {v:.4f}" for k, v in val.items()))
            record(val)
            if key not in val:
                raise ValueError(f"select_on {cfg.select_on!r}: validation has no {key} (it has {sorted(val)})")
            if val[key] < best.get(key, float("inf")):
                best = dict(val, step=step)
                if cfg.export == "best":
                    export(val)
            bar.set_postfix(loss=f"{np.mean(running):.3f}", val_d1=f"{val['val_d1']:.4f}",
                            prior=f"{val['val_d1_completion']:.4f}")
        if step % cfg.log_every == 0 or val:
            log.writerow([step, round(float(np.mean(running)), 5), lr_at(cfg, step - 1), val.get("val_d1", ""),
                          val.get("val_epe", ""), val.get("val_d1_completion", ""), round(elapsed, 1)])
            log_f.flush()
            running = []
        if step % cfg.val_every == 0:
            save_checkpoint()
        if max_minutes is not None and elapsed > max_minutes * 60:
            print(f"\nstopping at step {step} after {elapsed / 60:.1f} min (--max-minutes)")
            break
    save_checkpoint()
    bar.close()
    log_f.close()
    if cfg.export == "last" and step >= cfg.steps and not (Path(cfg.store) / cfg.name / cfg.version).exists():
        export(last_val or validate(task, val_data, device, cfg.seed, cfg.validate_as))
    print(f"best {key} {best.get(key, float('inf')):.4f} at step {best.get('step')}; checkpoint {ckpt}")
    return ckpt
