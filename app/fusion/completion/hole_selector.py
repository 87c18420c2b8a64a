"""The hole selector: in a street, each of SGBM's holes inside the tele FOV takes the value of one of its
four nearest matches (left and right in its row, above and below in its column), the one a small learned
scorer prefers.

Why: on KITTI a third of the FOV's wrong pixels are holes with a match left of them in their row (mostly
occlusions beside cars and posts; 2.17 of the 6.58 % on the 31 validation frames). The fixed rules close
them nearly as well as each other (the row's left match 2.18 points, the row's background 2.32, round 13's
nearer of the row's and the column's backgrounds 2.17), while the best of the four neighbours would leave
0.55: which neighbour continues the hidden surface depends on the picture. The scorer is a conditional
logit: every available neighbour k gets ``score_k = weights . f_k`` from the features of
:data:`FEATURES` (its direction, its distance, how far its colour is from the hole's, its SGBM
confidence, whether it is the farthest or the nearest of the four, and its disparity relative to the
farthest), and the hole takes the neighbour with the highest score. The features hold disparities only as
ratios, so a scene at k times the disparity gets the same choices and an answer k times as large.

The weights are fitted (:func:`fit_weights`) on the KITTI train split's holes with ground truth, to put
the probability on the neighbours that are right by D1; they ship in ``model_store/classical/hole-selector``
(a folder the networks' loader does not read: its versions sit one level deeper) with a manifest (training data and its terms, the cross-validated figures; docs/tuning.md, round 14).
Holes left of every match in their row (the strip the tele does not see) and rows without a match keep
what the fixed closing gave them.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from app.fusion.completion.holes import _hidden
from app.fusion.completion.rows import _row_neighbours
from app.geometry import TeleWideRig

log = logging.getLogger(__name__)

DIRECTIONS = ("left", "right", "up", "down")
# one feature vector per (hole, direction); the names say what the weights multiply
FEATURES = (tuple(f"is {d}" for d in DIRECTIONS)
            + ("log(1 + distance px)", "colour difference", "match confidence", "relative disparity")
            + tuple(f"farthest, {d}" for d in DIRECTIONS)
            + tuple(f"nearest, {d}" for d in DIRECTIONS)
            + tuple(f"colour difference, {d}" for d in DIRECTIONS))
# the colour is compared on the wide image blurred by this sigma (px), so noise and JPEG blocks do not count
BLUR_PX = 1.0
# a neighbour counts as the farthest (nearest) within this fraction of the farthest's (nearest's) disparity
TIE = 0.03
REPO_STORE = Path(__file__).resolve().parents[3] / "model_store"
SELECTOR_DIR = Path("classical") / "hole-selector"  # inside a model store; the networks' loader skips it


@dataclass(frozen=True)
class Candidates:
    """The four neighbours of the holes a selector may close, inside the tele FOV crop.

    holes: (h, w) bool, the holes with a match left of them in their row; values, confidences: (n, 4) of
    each hole's neighbours (NaN / 0 where a direction has none); available: (n, 4) bool; features:
    (n, 4, len(FEATURES)) float32; distances: (n, 4) px."""

    holes: np.ndarray
    values: np.ndarray
    confidences: np.ndarray
    distances: np.ndarray
    available: np.ndarray
    features: np.ndarray


def candidates(wide: np.ndarray, centre: np.ndarray, confidence: np.ndarray, rig: TeleWideRig) -> Candidates:
    """The neighbours and features of every hole of ``centre`` (wide frame, NaN = no match) inside the tele
    FOV that has a match left of it in its row."""
    x0, y0, x1, y1 = rig.tele_rect
    d = centre[y0:y1, x0:x1]
    c = confidence[y0:y1, x0:x1]
    valid = np.isfinite(d)
    holes = ~valid & ~_hidden(d)
    h, w = d.shape
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    cols = np.broadcast_to(np.arange(w)[None, :], (h, w))
    left, right, dist_l, dist_r = _row_neighbours(valid)
    up, down, dist_u, dist_d = (a.T for a in _row_neighbours(np.ascontiguousarray(valid.T)))
    ys, xs = np.nonzero(holes)
    image = cv2.GaussianBlur(wide[y0:y1, x0:x1].astype(np.float32), (0, 0), BLUR_PX) / np.float32(255)
    here = image[ys, xs]
    neighbours = ((rows, left, dist_l), (rows, right, dist_r), (up, cols, dist_u), (down, cols, dist_d))
    values, confs, dists, colour = (np.empty((len(ys), 4), np.float32) for _ in range(4))
    available = np.empty((len(ys), 4), bool)
    for k, (ny, nx, dist) in enumerate(neighbours):
        ny, nx = ny[ys, xs], nx[ys, xs]
        ok = (ny >= 0) & (nx >= 0)
        ny, nx = np.maximum(ny, 0), np.maximum(nx, 0)
        available[:, k] = ok
        values[:, k] = np.where(ok, d[ny, nx], np.nan)
        confs[:, k] = np.where(ok, c[ny, nx], 0)
        dists[:, k] = np.where(ok, dist[ys, xs], np.inf)
        colour[:, k] = np.where(ok, np.abs(image[ny, nx] - here).sum(axis=-1), 0)
    return Candidates(holes, values, confs, dists, available, _features(values, confs, dists, colour, available))


def _features(values: np.ndarray, confs: np.ndarray, dists: np.ndarray, colour: np.ndarray,
              available: np.ndarray) -> np.ndarray:
    n = len(values)
    with np.errstate(invalid="ignore", divide="ignore"):
        far = np.min(np.where(available, values, np.inf), axis=1, keepdims=True)
        near = np.max(np.where(available, values, -np.inf), axis=1, keepdims=True)
        relative = np.where(available, np.clip((values - far) / np.maximum(far, 1e-6), 0, 3), 0)
    is_far = available & (values <= far * (1 + TIE))
    is_near = available & (values >= near * (1 - TIE))
    eye = np.eye(4, dtype=np.float32)[None]
    parts = [np.broadcast_to(eye, (n, 4, 4)),
             np.where(available, np.log1p(np.where(available, dists, 0)), 0)[..., None],
             colour[..., None], confs[..., None], relative[..., None],
             is_far[..., None] * eye, is_near[..., None] * eye, colour[..., None] * eye]
    return np.concatenate([np.asarray(p, np.float32) for p in parts], axis=-1)


@dataclass(frozen=True)
class HoleSelector:
    """A fitted scorer: ``weights`` (len(FEATURES),), and where it came from (``tag``: name@version)."""

    weights: np.ndarray
    tag: str = "unfitted"

    def __post_init__(self) -> None:
        if self.weights.shape != (len(FEATURES),) or not np.isfinite(self.weights).all():
            raise ValueError(f"a hole selector needs {len(FEATURES)} finite weights, got {self.weights.shape}")

    def choose(self, cands: Candidates) -> np.ndarray:
        """(n,) the index of the direction each hole takes (-1 for a hole with no neighbour)."""
        return self.pick(cands.features, cands.available)

    def pick(self, features: np.ndarray, available: np.ndarray) -> np.ndarray:
        """:meth:`choose` from the candidates' ``features`` (n, 4, len(FEATURES)) and ``available`` (n, 4)."""
        scores = np.where(available, features @ self.weights.astype(np.float32), -np.inf)
        return np.where(available.any(axis=1), np.argmax(scores, axis=1), -1)

    def close(self, wide: np.ndarray, centre: np.ndarray, confidence: np.ndarray, rig: TeleWideRig,
              closed: np.ndarray, closed_confidence: np.ndarray,
              decay_px: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
        """``closed`` (the fixed closing of ``centre``'s FOV holes) with every hole that has a match left
        of it in its row replaced by its chosen neighbour's value, and that neighbour's confidence times
        exp(-distance / decay_px)."""
        cands = candidates(wide, centre, confidence, rig)
        pick = self.choose(cands)
        rows = np.flatnonzero(pick >= 0)
        k = pick[rows]
        x0, y0, _, _ = rig.tele_rect
        ys, xs = np.nonzero(cands.holes)
        ys, xs = ys[rows] + y0, xs[rows] + x0
        out_d, out_c = closed.astype(np.float32).copy(), closed_confidence.astype(np.float32).copy()
        out_d[ys, xs] = cands.values[rows, k]
        out_c[ys, xs] = cands.confidences[rows, k] * np.exp(-cands.distances[rows, k] / decay_px)
        return out_d, out_c


def right_choices(cands: Candidates, gt_crop: np.ndarray) -> np.ndarray:
    """(n, 4) bool: the neighbours whose value is right by D1 (error <= 3 px or <= 5 %) for each hole,
    against ``gt_crop``, the tele FOV crop of the ground truth (NaN or <= 0 = unlabelled)."""
    gt = gt_crop[cands.holes][:, None]
    err = np.abs(cands.values - gt)
    return cands.available & np.isfinite(err) & ((err <= 3.0) | (err <= 0.05 * gt))


def fit_weights(features: np.ndarray, available: np.ndarray, right: np.ndarray,
                l2: float = 1e-3) -> np.ndarray:
    """Weights that maximise the mean log-probability of choosing a right neighbour (a softmax over the
    available ones), over the holes with at least one right neighbour; an L2 penalty keeps them finite
    when a feature separates the data. L-BFGS in float64."""
    import torch

    keep = right.any(axis=1)
    f = torch.from_numpy(features[keep].astype(np.float64))
    avail = torch.from_numpy(available[keep])
    good = torch.from_numpy(right[keep])
    w = torch.zeros(f.shape[-1], dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w], max_iter=500, tolerance_grad=1e-9, tolerance_change=1e-12,
                            line_search_fn="strong_wolfe")

    def loss_fn():
        opt.zero_grad()
        logp = torch.log_softmax((f @ w).masked_fill(~avail, -1e9), dim=-1)
        loss = -torch.logsumexp(logp.masked_fill(~good, -1e9), dim=-1).mean() + l2 * (w ** 2).sum()
        loss.backward()
        return loss

    opt.step(loss_fn)
    return w.detach().numpy().astype(np.float32)


# -- the shipped selector ----------------------------------------------------------------------------

WEIGHTS_FILE = "weights.json"


def save_selector(folder: Path, weights: np.ndarray, manifest: dict) -> Path:
    """Write ``weights`` and a manifest (``manifest`` plus the weights' sha256 and the feature names) into
    ``folder``; returns the manifest's path."""
    import hashlib

    folder.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"features": list(FEATURES), "weights": [float(x) for x in weights]}, indent=2) + "\n"
    (folder / WEIGHTS_FILE).write_text(text)
    record = dict(manifest, sha256=hashlib.sha256(text.encode()).hexdigest(), weights_file=WEIGHTS_FILE)
    (folder / "manifest.json").write_text(json.dumps(record, indent=2) + "\n")
    (folder / "MODEL_CARD.md").write_text(_card(record, weights))
    return folder / "manifest.json"


def _card(record: dict, weights: np.ndarray) -> str:
    """The model card beside the manifest: what it is, what it was fitted on, what it measures."""
    metrics = "\n".join(f"- `{k}`: {v}" for k, v in record["metrics"].items())
    table = "\n".join(f"| {name} | {w:+.3f} |" for name, w in zip(FEATURES, weights))
    return f"""# {record['name']} {record['version']}

{record['architecture']}. In a street, each hole of SGBM's matches inside the tele FOV that has a match left of
it in its row takes the value of the one of its four nearest matches (left, right, above, below) that scores
highest; the FOV's other holes keep the fixed closing. No network: {len(FEATURES)} weights.

- Fitted on: {record['training']['data']} (the names are in `manifest.json`).
- How: {record['training']['steps']}; reproduce with `{record['training']['command']}`.
- Terms of the data it was fitted on: {record['data_terms']}.
- sha256 of `{record['weights_file']}`: `{record['sha256']}`.

Measured (FOV D1 %, KITTI street frames; `cv_*`: per fold of a 5-fold cross-validation over scene groups,
fitted on the other four; `val_*`: the validation split, fitted on the train split):

{metrics}

Falls short: it only chooses among measured neighbours, so a hole whose four neighbours are all wrong stays
wrong (0.55 of the 2.17 FOV points of the validation frames' holes); it was fitted on KITTI streets only and
runs only where the street test passes.

| feature | weight |
|---|---|
{table}
"""


def load_selector(folder: Path) -> HoleSelector:
    """The selector of a version folder, after checking its manifest's sha256 and its feature names
    against this code's; ValueError when either does not match or a file is unreadable."""
    import hashlib

    try:
        manifest = json.loads((folder / "manifest.json").read_text())
        text = (folder / manifest["weights_file"]).read_text()
    except (OSError, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(f"{folder}: cannot read the hole selector: {exc}") from exc
    if hashlib.sha256(text.encode()).hexdigest() != manifest.get("sha256"):
        raise ValueError(f"{folder}: the weights' sha256 does not match the manifest's; refused")
    record = json.loads(text)
    if tuple(record["features"]) != FEATURES:
        raise ValueError(f"{folder}: fitted on other features than this code computes; refused")
    return HoleSelector(np.asarray(record["weights"], np.float32), f"{manifest['name']}@{manifest['version']}")


def shipped_selector(store: Path | str | None = None) -> HoleSelector | None:
    """The newest version in a model store's ``classical/hole-selector`` folder (the repository's
    ``model_store`` when ``store`` is None), or None (logged) when there is none or it fails its checks: a
    street's FOV holes then keep the fixed closing (``centre_holes='background_column'``). A deployment
    that must not use weights fitted on KITTI removes that folder from its store."""
    return _newest(REPO_STORE / SELECTOR_DIR if store is None else Path(store) / SELECTOR_DIR)


def _versions(folder: Path) -> list[Path]:
    return sorted((p for p in folder.glob("*") if (p / "manifest.json").is_file()),
                  key=lambda p: tuple(int(x) for x in p.name.split(".") if x.isdigit()))


def catalogue_entry(store: Path | str) -> dict | None:
    """What the service's model catalogue (``GET /v1/models``) says of a store's hole selector: its newest
    manifest's name, version, architecture, sha256 and metrics, and ``error`` (None when it passes
    :func:`load_selector`'s checks); None when the store holds none."""
    versions = _versions(Path(store) / SELECTOR_DIR)
    if not versions:
        return None
    manifest: dict = {}
    error = None
    try:
        manifest = json.loads((versions[-1] / "manifest.json").read_text())
        load_selector(versions[-1])
    except (OSError, json.JSONDecodeError, ValueError) as exc:
        error = str(exc)
    return {"name": manifest.get("name", "hole-selector"), "version": manifest.get("version", versions[-1].name),
            "architecture": manifest.get("architecture", "?"), "sha256": manifest.get("sha256", ""),
            "metrics": manifest.get("metrics", {}), "error": error}


@lru_cache(maxsize=8)
def _newest(folder: Path) -> HoleSelector | None:
    versions = _versions(folder)
    if not versions:
        log.warning("no hole selector in %s: a street's FOV holes take the fixed closing", folder)
        return None
    try:
        return load_selector(versions[-1])
    except ValueError as exc:
        log.error("hole selector not loaded (%s): a street's FOV holes take the fixed closing", exc)
        return None
