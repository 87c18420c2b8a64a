"""The on-disk model store: one folder per model version, with weights, a manifest and a model card.

Layout::

    model_store/<name>/<version>/
        model.safetensors   the weights (safetensors: no pickle, nothing executes on load)
        manifest.json       architecture, config, preprocessing, sha256, training and measured metrics
        MODEL_CARD.md       the same facts for people

The manifest is the single source of truth for how a model is built and fed: a request never changes a
model's architecture. The loader refuses a weights file whose sha256 differs from the manifest's.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.errors import ModelIntegrityError
from app.inference.modes import MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION

if TYPE_CHECKING:
    import torch

# The architectures a manifest may name: the keys of app.nets.registry.NETWORKS (a test keeps the two equal).
# Named here rather than imported from there because that module builds networks and so imports torch, which
# the web process, which reads and verifies the store but runs no network, never needs.
ARCHITECTURES = (MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION)

WEIGHTS_FILE = "model.safetensors"
MANIFEST_FILE = "manifest.json"
CARD_FILE = "MODEL_CARD.md"


@dataclass(frozen=True)
class Preprocessing:
    """How inputs reach the network; it travels with the weights.

    work_width: the wide image is resized to this width (keeping its aspect) before the network runs,
        and disparities are scaled back by the inverse factor; 0 runs at the input size.
    maxdisp: the network's maximum disparity at the working size, in working pixels.
    input_multiple: H and W are padded to a multiple of this.
    prior_completion: for a network with a prior channel, the classical completion settings
        (``app.fusion.completion.CompletionConfig`` as a dict) its prior was computed with in training, so
        the pipeline feeds it the same prior even after the service's own ``prop`` settings change.
    scale_reference_px: for a network fed disparities, the scene scale (median measured disparity in the
        tele FOV, working px) its inputs are normalised to (:mod:`app.fusion.scale`); None feeds them as
        measured.
    min_scale_px: the smallest scene scale (working px) the network is trusted with, the 5th percentile of
        its training scenes' (:func:`app.fusion.scale.scale_floor`); ``auto`` answers a scene below it
        without the network. None: no floor.
    """

    work_width: int = 640
    maxdisp: int = 96
    input_multiple: int = 32
    prior_completion: dict[str, Any] | None = None
    scale_reference_px: float | None = None
    min_scale_px: float | None = None


@dataclass(frozen=True)
class Manifest:
    name: str
    version: str
    architecture: str                  # one of ARCHITECTURES, a key of app.nets.registry.NETWORKS
    profile: str                       # "lite", "paper", "tiny", or "custom"
    config: dict[str, Any]             # the network Config.to_dict()
    preprocessing: Preprocessing
    sha256: str
    training: dict[str, Any] = field(default_factory=dict)   # data, seeds, steps, command, hardware
    metrics: dict[str, Any] = field(default_factory=dict)    # measured, with the command that measured them
    licence: str = "Apache-2.0"
    notes: str = ""

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Manifest:
        try:
            d = dict(d)
            d["preprocessing"] = Preprocessing(**d.get("preprocessing", {}))
            return cls(**d)
        except TypeError as exc:
            raise ModelIntegrityError(f"malformed manifest: {exc}") from exc

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _version_key(v: str) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in v.lstrip("v").replace("-", ".").split("."))


def latest_versions(store: Path) -> dict[str, Path]:
    """name -> folder of its highest version, for every model folder in the store."""
    found: dict[str, Path] = {}
    if not store.is_dir():
        return found
    for name_dir in sorted(p for p in store.iterdir() if p.is_dir()):
        versions = [p for p in name_dir.iterdir() if p.is_dir() and (p / "manifest.json").is_file()]
        if versions:
            found[name_dir.name] = max(versions, key=lambda p: _version_key(p.name))
    return found


def read_manifest(version_dir: Path) -> Manifest:
    path = version_dir / MANIFEST_FILE
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ModelIntegrityError(f"cannot read {path}: {exc}") from exc
    m = Manifest.from_dict(raw)
    if m.architecture not in ARCHITECTURES:
        raise ModelIntegrityError(f"{path}: unknown architecture {m.architecture!r}; known: {sorted(ARCHITECTURES)}")
    return m


def verify_weights(version_dir: Path, manifest: Manifest) -> Path:
    """The weights file of a version, after checking that it exists and has the manifest's sha256."""
    weights = version_dir / WEIGHTS_FILE
    if not weights.is_file():
        raise ModelIntegrityError(f"{weights} is missing")
    actual = sha256_file(weights)
    if actual != manifest.sha256:
        raise ModelIntegrityError(
            f"{weights}: sha256 {actual} does not match the manifest's {manifest.sha256}; the file is "
            "corrupt or was replaced, so it is refused")
    return weights


def load_network(version_dir: Path, manifest: Manifest | None = None) -> tuple[torch.nn.Module, Manifest]:
    """Build the network from its manifest, verify the weights' sha256 and load them (eval mode)."""
    from safetensors.torch import load_file

    from app.nets.registry import build_network

    manifest = manifest or read_manifest(version_dir)
    weights = verify_weights(version_dir, manifest)
    net = build_network(manifest.architecture, manifest.config)
    state = load_file(str(weights))
    missing, unexpected = net.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise ModelIntegrityError(f"{weights}: weights do not fit the architecture "
                                  f"(missing {missing[:5]}, unexpected {unexpected[:5]})")
    return net.eval(), manifest


def save_model(store: Path, name: str, version: str, net: torch.nn.Module, architecture: str, profile: str,
               config: dict[str, Any], preprocessing: Preprocessing, training: dict[str, Any] | None = None,
               metrics: dict[str, Any] | None = None, notes: str = "", licence: str = "Apache-2.0") -> Path:
    """Write a model version into the store (weights, manifest with sha256, model card). ``licence`` is the
    weights' licence, which the training data's terms decide (KITTI's non-commercial terms carry over)."""
    from safetensors.torch import save_file

    vdir = Path(store) / name / version
    vdir.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous().cpu() for k, v in net.state_dict().items()}
    save_file(state, str(vdir / WEIGHTS_FILE))
    manifest = Manifest(name=name, version=version, architecture=architecture, profile=profile, config=config,
                        preprocessing=preprocessing, sha256=sha256_file(vdir / WEIGHTS_FILE),
                        training=training or {}, metrics=metrics or {}, licence=licence, notes=notes)
    write_manifest(vdir, manifest)
    return vdir


def promote(version_dir: Path, store: Path, version: str, how: str, notes: str = "") -> Path:
    """Copy a trained model version (e.g. an ablation arm's export) into ``store`` as ``version``.

    The weights are copied byte for byte and verified; the manifest keeps its training record and
    measured metrics, gets the new version, says in ``training.promoted_from`` where it came from and
    why (``how``), and replaces the notes when ``notes`` is given."""
    import shutil

    manifest = read_manifest(version_dir)
    load_network(version_dir, manifest)  # refuses corrupt weights before anything is written
    target = Path(store) / manifest.name / version
    if target.exists():
        raise FileExistsError(f"{target} exists; promote to a new version")
    target.mkdir(parents=True)
    shutil.copyfile(version_dir / WEIGHTS_FILE, target / WEIGHTS_FILE)
    training = dict(manifest.training, promoted_from=f"{version_dir} ({manifest.name} {manifest.version}): {how}")
    write_manifest(target, replace(manifest, version=version, training=training, notes=notes or manifest.notes))
    return target


def write_manifest(version_dir: Path, manifest: Manifest) -> None:
    (version_dir / MANIFEST_FILE).write_text(json.dumps(manifest.to_dict(), indent=2, sort_keys=True) + "\n")
    (version_dir / CARD_FILE).write_text(render_card(manifest))


_KIND_NAMES = {"kitti": "KITTI streets", "middlebury": "Middlebury rooms", "eth3d": "ETH3D"}


def _cv_table(cv: dict, evaluation: list[dict]) -> list[str]:
    """The card's table of cross-validated D1-all per kind (cen / sur, fold mean ± sd; ETH3D's bad-1),
    beside Motorcycle's (measured only, from the evaluation rows), and where a mode loses to prop."""
    kinds = [k for k in _KIND_NAMES if k in cv["modes"]["prop"]]
    moto = {r["method"]: r["d1_all"] for r in evaluation if r["dataset"] == "motorcycle"}
    lines = ["Cross-validated over physical scene groups, on the scenes this model did not train on (D1-all %, "
             "cen / sur, then the mean ± sd over folds; docs/cross_validation.md):", "",
             "| mode (stereo=classical) | " + " | ".join(
                 f"{_KIND_NAMES[k]} ({cv['modes']['prop'][k]['scenes']})" for k in kinds)
             + " | ETH3D bad-1 | Motorcycle (measured only) |",
             "|---" * (len(kinds) + 3) + "|"]
    for mode, per_kind in cv["modes"].items():
        cells = [f"{f['d1_all']:.1f} ({f['d1_cen']:.1f} / {f['d1_sur']:.1f}), {f['fold_mean']:.1f} ± {f['fold_std']:.1f}"
                 for f in (per_kind[k] for k in kinds)]
        bad1 = f"{per_kind['eth3d']['bad1_all']:.1f}" if "eth3d" in per_kind else "-"
        motorcycle = moto.get(f"{mode}/classical")
        lines.append(f"| `{mode}` | " + " | ".join(cells) + f" | {bad1} | "
                     + (f"{motorcycle:.1f}" if motorcycle is not None else "-") + " |")
    lines.append("")
    for mode, kinds_lost in cv["loses_to_prop_on"].items():
        lines.append(f"- `{mode}` loses to `prop` (by more than 0.5 points) on: "
                     + (", ".join(_KIND_NAMES[k] for k in kinds_lost) if kinds_lost else "no kind"))
    lines += [f"- Reproduce: `{cv['command']}`, then `python -m app evaluate ... --write-cards --cv-scores` "
              "with that file (the README's command)", ""]
    return lines


def render_card(m: Manifest) -> str:
    """The human model card, generated from the manifest so the two never disagree."""
    lines = [f"# {m.name} {m.version}", "", f"- Architecture: `{m.architecture}`, profile `{m.profile}`",
             f"- Preprocessing: work width {m.preprocessing.work_width} px, maxdisp {m.preprocessing.maxdisp} "
             f"(working px), input multiple {m.preprocessing.input_multiple}",
             f"- Weights sha256: `{m.sha256}`", f"- Licence: {m.licence}", ""]
    if m.notes:
        lines += ["## Notes", "", m.notes, ""]
    lines += ["## Training", ""]
    lines += [f"- {k}: {json.dumps(v) if not isinstance(v, str) else v}" for k, v in m.training.items()] or ["- (none)"]
    lines += ["", "## Measured metrics", ""]
    if "cross_validated" in m.metrics:
        lines += _cv_table(m.metrics["cross_validated"], m.metrics.get("evaluation", []))
    lines += [f"- {k}: {json.dumps(v) if not isinstance(v, str) else v}" for k, v in m.metrics.items()
              if k != "cross_validated"] or ["- (none yet)"]
    lines += ["", "## Config", "", "```json", json.dumps(m.config, indent=2, sort_keys=True), "```", ""]
    return "\n".join(lines)
