"""Where a model's ONNX graphs live, and how a set of them is recognised as complete and unaltered.

Torch-free on purpose: the web process reads these files to report what serves each model, and never
builds a network. Writing them is :mod:`app.inference.onnx_export`.

Every model version exports to a *bundle*: one ``<graph>.onnx`` per graph of its network plus a
``<graph>.json`` manifest beside each (inputs, sizes, pre- and post-processing, the source weights'
sha256, the opset; docs/onnx.md). A bundle is looked for in two places, in this order:

* ``model_store/<name>/<version>/onnx/``: files shipped with the model (``python -m app export onnx
  --out model_store`` writes them there);
* ``<cache>/<weights sha256>/``: the cache the service exports into at start-up when nothing was shipped
  (``TW_ONNX_CACHE``). Keyed by the weights' sha256, so a retrained model never meets an old graph.

A bundle counts only when every graph it should hold is there, each manifest names the same weights
sha256, format and opset as this code, and each graph file has the sha256 its manifest records.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.inference.model_store import sha256_file
from app.inference.modes import MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION

#: The ONNX opset of every exported graph. 18 is the lowest the torch.export-based exporter writes, and is
#: read by ONNX Runtime >= 1.14, TensorRT >= 8.6 and the Qualcomm and Apple converters of 2024 on.
OPSET = 18
#: The layout of the manifests; a change that a reader must know about bumps it (and re-exports caches).
FORMAT = "tele-wide-onnx/1"
SHIPPED_DIR = "onnx"
#: The networks' graphs by role. MT-TW-SMNet has one graph with both branches (the extractor runs once for
#: both) and one per branch, pruned from it, for the modes that read only one (a graph runs all of its nodes
#: whichever outputs are asked for).
ROLES: dict[str, tuple[str, ...]] = {MT_TW_SMNET: ("sm_side", "sm", "side"), RGBD_SIDENET: ("main",),
                                     SHG_FUSION: ("main",)}


def default_cache() -> Path:
    """``$XDG_CACHE_HOME/tele-wide-depth/onnx`` (``~/.cache/...``): outside the git-tracked model store."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "tele-wide-depth" / "onnx"


def roles(architecture: str, config: dict[str, Any]) -> tuple[str, ...]:
    """The graphs a network of ``architecture`` / ``config`` exports to (TW-SMNet(W) has no SIDE branch)."""
    if architecture == MT_TW_SMNET and not config.get("side_branch", True):
        return ("sm",)
    return ROLES[architecture]


def graph_stem(name: str, role: str) -> str:
    """File stem of a graph: the model name for its main (or both-branch) graph, ``name.role`` otherwise."""
    return name if role in ("main", "sm_side") else f"{name}.{role}"


def cache_dir(cache_root: Path, sha256: str) -> Path:
    return Path(cache_root) / sha256


def shipped_dir(version_dir: Path) -> Path:
    return Path(version_dir) / SHIPPED_DIR


@dataclass(frozen=True)
class OnnxGraph:
    """One exported graph: its file, the file's sha256 and its manifest (docs/onnx.md)."""

    role: str
    path: Path
    sha256: str
    manifest: dict[str, Any]

    @property
    def min_hw(self) -> tuple[int, int]:
        s = self.manifest["sizes"]
        return int(s["min_height"]), int(s["min_width"])

    @property
    def max_hw(self) -> tuple[int, int]:
        s = self.manifest["sizes"]
        return int(s["max_height"]), int(s["max_width"])

    @property
    def multiple(self) -> int:
        return int(self.manifest["sizes"]["multiple"])

    def accepts(self, hw: tuple[int, int]) -> bool:
        """Whether the graph computes what the network computes at input size ``hw`` (padded, working grid)."""
        (lo_h, lo_w), (hi_h, hi_w), m = self.min_hw, self.max_hw, self.multiple
        h, w = hw
        return h % m == 0 and w % m == 0 and lo_h <= h <= hi_h and lo_w <= w <= hi_w


@dataclass(frozen=True)
class OnnxBundle:
    """The graphs of one model version, found complete and verified in ``folder``."""

    folder: Path
    graphs: dict[str, OnnxGraph]

    def checksums(self) -> dict[str, str]:
        """graph file name -> its sha256, as ``/v1/models`` reports them."""
        return {g.path.name: g.sha256 for g in self.graphs.values()}


def read_bundle(folder: Path, name: str, architecture: str, config: dict[str, Any], sha256: str
                ) -> OnnxBundle | None:
    """The bundle in ``folder`` if it is complete and matches the weights ``sha256``, else None."""
    graphs: dict[str, OnnxGraph] = {}
    for role in roles(architecture, config):
        stem = graph_stem(name, role)
        path, meta_path = folder / f"{stem}.onnx", folder / f"{stem}.json"
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, json.JSONDecodeError):
            return None
        model = meta.get("model", {})
        if (meta.get("format") != FORMAT or meta.get("opset") != OPSET or model.get("sha256") != sha256
                or meta.get("file") != path.name or not path.is_file()):
            return None
        actual = sha256_file(path)
        if actual != meta.get("onnx_sha256"):
            return None
        graphs[role] = OnnxGraph(role, path, actual, meta)
    return OnnxBundle(folder, graphs)


def find_bundle(version_dir: Path, name: str, architecture: str, config: dict[str, Any], sha256: str,
                cache_root: Path | None) -> OnnxBundle | None:
    """The shipped bundle of a model version, else its cached one, else None (not exported yet)."""
    for folder in (shipped_dir(version_dir), cache_dir(cache_root or default_cache(), sha256)):
        bundle = read_bundle(folder, name, architecture, config, sha256)
        if bundle is not None:
            return bundle
    return None


__all__ = ["FORMAT", "OPSET", "OnnxBundle", "OnnxGraph", "cache_dir", "default_cache", "find_bundle",
           "graph_stem", "read_bundle", "roles", "sha256_file", "shipped_dir"]
