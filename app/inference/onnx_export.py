"""ONNX export of the shipped networks: exactly the tensors the predictor feeds them, with dynamic H and W.

Each network is wrapped in a small module whose inputs are the tensors :class:`app.inference.predictor.
Predictor` passes to ``forward`` (images and disparity maps on the padded working grid) and whose outputs
are the final ``disparity`` and ``confidence``; everything between (RGB normalisation, the division of
disparity inputs by ``maxdisp``, NaN handling, the soft-argmax and its confidence) is inside the graph.

The exporter is ``torch.onnx.export(dynamo=True)`` (torch.export + onnxscript), with H and W declared
as multiples of the input multiple over a range. The TorchScript exporter (``dynamo=False``) was tried
and rejected: it records the feature extractor's ``interpolate(size=(h, w))`` with the trace's sizes as
constants, so its graphs fail on any other size. The range's lower end is where the network stops being
one graph: below it the SPP pools clamp to the map (features.clamped_pool) and the cost volume has fewer
shifts than ``maxdisp / 4``, so the torch code takes other branches; :func:`size_limits` computes it and
the manifest states it. Within the range, every graph is checked against PyTorch when it is written
(:data:`TOLERANCE_PX`), and a graph that misses is refused.

MT-TW-SMNet's single-branch graphs are pruned from its two-branch graph with ``onnx.utils.Extractor``
(the same nodes, so the same numbers), not exported again.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from app.errors import ModelIntegrityError
from app.inference.model_store import Manifest
from app.inference.modes import MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION
from app.inference.onnx_files import (
    FORMAT,
    OPSET,
    OnnxBundle,
    cache_dir,
    find_bundle,
    graph_stem,
    read_bundle,
    roles,
    sha256_file,
    shipped_dir,
)

log = logging.getLogger(__name__)

#: The largest disparity difference (working px) between ONNX Runtime and PyTorch a graph may show on its
#: check inputs; the issue's bound on the parity test, in wide px, is the same number.
TOLERANCE_PX = 0.01
MAX_SIDE_PX = 4096
#: The hourglasses halve the 1/4-resolution maps twice; 2 px left at 1/16 keeps every size > 1, so
#: torch.export never specialises a size-1 axis.
_MIN_SIDE_PX = 32
_TRACE_HW = (128, 384)


# -- what each network takes and gives -------------------------------------------------------------------
def _inputs(manifest: Manifest) -> list[tuple[str, int]]:
    """(name, channels) of the graph's inputs, in order."""
    cfg = manifest.config
    if manifest.architecture == MT_TW_SMNET:
        return [("left", 3), ("right", 3)]
    if manifest.architecture == RGBD_SIDENET:
        extra = [(n, 1) for n, flag in (("sparse", "sparse_channel"), ("valid", "validity_channel"),
                                         ("prior", "prior_channel")) if cfg.get(flag)]
        return [("image", 3), *extra]
    if manifest.architecture == SHG_FUSION:
        return [("disp_a", 1), ("disp_b", 1)] + ([("image", 3)] if cfg.get("image_channel") else [])
    raise ValueError(f"no ONNX export for architecture {manifest.architecture!r}")


def _outputs(manifest: Manifest, role: str) -> list[str]:
    if manifest.architecture == MT_TW_SMNET:
        branches = {"sm_side": ("sm", "side"), "sm": ("sm",), "side": ("side",)}[role]
        return [f"{b}_{k}" for b in branches for k in ("disparity", "confidence")]
    return ["disparity", "confidence"]


def graph_inputs(manifest: Manifest, role: str) -> list[tuple[str, int]]:
    """The inputs of one graph (MT-TW-SMNet's SIDE-only graph takes the left image alone)."""
    ins = _inputs(manifest)
    return ins[:1] if manifest.architecture == MT_TW_SMNET and role == "side" else ins


def size_limits(manifest: Manifest) -> dict[str, int]:
    """The input sizes (padded working grid, px) for which the graph is the network: multiples of the input
    multiple from these minima to :data:`MAX_SIDE_PX`. Below a minimum the torch code branches on the size
    (SPP pools clamped to the map, fewer cost-volume shifts), which one graph cannot follow."""
    cfg = manifest.config
    m = int(cfg["input_multiple"])
    lo_h = lo_w = _MIN_SIDE_PX
    uses_spp = manifest.architecture == MT_TW_SMNET or (manifest.architecture == RGBD_SIDENET
                                                        and cfg.get("encoder", "conv") == "conv")
    if uses_spp:
        pools = cfg["features"].get("spp_pools") or [1]
        lo_h = lo_w = max(lo_h, 4 * max(pools))
    if manifest.architecture == MT_TW_SMNET:
        lo_w = max(lo_w, int(cfg["maxdisp"]))  # the volume's maxdisp/4 shifts at 1/4 resolution
    up = lambda v: -(-v // m) * m
    return {"multiple": m, "min_height": up(lo_h), "min_width": up(lo_w), "max_height": MAX_SIDE_PX,
            "max_width": MAX_SIDE_PX}


class _MTGraph(nn.Module):
    def __init__(self, net: nn.Module, run_side: bool) -> None:
        super().__init__()
        self.net, self.run_side = net, run_side

    def forward(self, left: Tensor, right: Tensor) -> tuple[Tensor, ...]:
        out = self.net(left, right, run_sm=True, run_side=self.run_side)
        res = [out.sm.disparity, out.sm.confidence]
        if self.run_side:
            res += [out.side.disparity, out.side.confidence]
        return tuple(res)


class _SIDEGraph(nn.Module):
    def __init__(self, net: nn.Module, names: list[str]) -> None:
        super().__init__()
        self.net, self.names = net, names

    def forward(self, image: Tensor, *maps: Tensor) -> tuple[Tensor, Tensor]:
        out = self.net(image, **dict(zip(self.names, maps)))
        return out.disparity, out.confidence


class _FusionGraph(nn.Module):
    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, disp_a: Tensor, disp_b: Tensor, image: Tensor | None = None) -> tuple[Tensor, Tensor]:
        out = self.net(disp_a, disp_b, image=image)
        return out.disparity, out.confidence


def _wrapper(net: nn.Module, manifest: Manifest, role: str) -> nn.Module:
    if manifest.architecture == MT_TW_SMNET:
        return _MTGraph(net, run_side=role == "sm_side").eval()
    if manifest.architecture == RGBD_SIDENET:
        return _SIDEGraph(net, [n for n, _ in _inputs(manifest)[1:]]).eval()
    return _FusionGraph(net).eval()


def check_inputs(manifest: Manifest, hw: tuple[int, int], seed: int = 0) -> dict[str, Tensor]:
    """Deterministic inputs of the graph's kind at ``hw``: RGB in [0, 1], disparity maps in working px
    within ``maxdisp`` with a few zero ("no value") pixels, sparse samples on ~5 % of the pixels."""
    g = torch.Generator().manual_seed(seed)
    h, w = hw
    maxdisp = float(manifest.config["maxdisp"])
    mask = (torch.rand(1, 1, h, w, generator=g) < 0.05).float()
    out: dict[str, Tensor] = {}
    for name, channels in _inputs(manifest):
        if channels == 3:
            out[name] = torch.rand(1, 3, h, w, generator=g)
        elif name == "valid":
            out[name] = mask
        else:
            smooth = torch.nn.functional.interpolate(torch.rand(1, 1, max(h // 16, 1), max(w // 16, 1),
                                                                generator=g) * 0.6 * maxdisp,
                                                     size=(h, w), mode="bilinear", align_corners=False)
            out[name] = smooth * mask if name == "sparse" else smooth
    return out


# -- export -----------------------------------------------------------------------------------------------
def _export_proto(net: nn.Module, manifest: Manifest, role: str):
    """torch.onnx.export of one graph -> its ModelProto (dynamic H, W)."""
    ins = graph_inputs(manifest, role)
    limits = size_limits(manifest)
    m = limits["multiple"]
    # H and W as multiples of m, so shape arithmetic in the graph (pools, strides) stays exact
    hdim = torch.export.Dim("h_blocks", min=limits["min_height"] // m, max=MAX_SIDE_PX // m) * m
    wdim = torch.export.Dim("w_blocks", min=limits["min_width"] // m, max=MAX_SIDE_PX // m) * m
    sample = check_inputs(manifest, _TRACE_HW)
    args = tuple(sample[n] for n, _ in ins)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's own deprecation and tracing notes
        program = torch.onnx.export(
            _wrapper(net, manifest, role), args, None, input_names=[n for n, _ in ins],
            output_names=_outputs(manifest, role), opset_version=OPSET, dynamo=True, external_data=False,
            dynamic_shapes=_dynamic_shapes(manifest, len(ins), {2: hdim, 3: wdim}), optimize=True, verbose=False)
    return program.model_proto


def _dynamic_shapes(manifest: Manifest, n_inputs: int, hw: dict) -> tuple:
    """torch.export's dynamic_shapes in the structure of the wrapper's signature (the SIDE wrapper takes its
    maps as ``*maps``, one nested tuple)."""
    if manifest.architecture == RGBD_SIDENET:
        return (hw, tuple(hw for _ in range(n_inputs - 1)))
    return tuple(hw for _ in range(n_inputs))


def _prune(proto, inputs: list[str], outputs: list[str]):
    """The subgraph of ``proto`` that computes ``outputs`` from ``inputs`` (same nodes, same numbers)."""
    import onnx.utils

    return onnx.utils.Extractor(proto).extract_model(inputs, outputs)


def _describe_inputs(manifest: Manifest, role: str) -> list[dict[str, Any]]:
    cfg = manifest.config
    maxdisp = cfg["maxdisp"]
    text = {
        "left": "the wide image on the working grid, RGB in [0, 1]",
        "right": "the tele image placed into the working grid at its rectangle (W convention), RGB in [0, 1], "
                 "zero outside the tele rectangle",
        "image": "the wide image on the working grid, RGB in [0, 1]",
        "sparse": f"sparse disparity samples in working px (0 = no sample); divided by maxdisp={maxdisp} inside",
        "valid": "1 where `sparse` holds a sample, else 0",
        "prior": f"dense prior disparity in working px (0 = none); divided by maxdisp={maxdisp} inside",
        "disp_a": f"first disparity map (RGBD-SHG-SIDENet's), working px (0 = none); divided by maxdisp={maxdisp}",
        "disp_b": f"second disparity map (the stereo estimate, or its classical completion), working px (0 = none); "
                  f"divided by maxdisp={maxdisp}",
    }
    return [{"name": n, "shape": [1, c, "H", "W"], "dtype": "float32", "layout": "NCHW", "description": text[n]}
            for n, c in graph_inputs(manifest, role)]


def _describe_outputs(manifest: Manifest, role: str) -> list[dict[str, Any]]:
    out = []
    for name in _outputs(manifest, role):
        if name.endswith("disparity"):
            out.append({"name": name, "shape": [1, "H", "W"], "dtype": "float32", "units": "working-grid px",
                        "description": "disparity on the padded working grid; wide px after the post-processing "
                                       "(crop, resize to the wide image, divide by scale)"})
        else:
            out.append({"name": name, "shape": [1, "H", "W"], "dtype": "float32", "units": "1, in [0, 1]",
                        "description": "probability mass of the disparity bins within one bin of the estimate"})
    return out


def graph_manifest(manifest: Manifest, role: str, file: str, onnx_sha256: str,
                   verified: list[dict[str, Any]]) -> dict[str, Any]:
    """Everything a device team needs to run one graph as the service does (docs/onnx.md)."""
    import onnx

    cfg, pre = manifest.config, manifest.preprocessing
    limits = size_limits(manifest)
    maps = [n for n, c in graph_inputs(manifest, role) if c == 1]
    pre_doc: dict[str, Any] = {
        "work_width": pre.work_width,
        "working_grid": "wide image H x W -> h = max(8, round(H * work_width / W)), w = work_width "
                        "(work_width 0: h, w = H, W); scale = w / W working px per wide px",
        "image_resize": "cv2.resize to (w, h): INTER_AREA when w < W, else INTER_LINEAR; uint8 RGB / 255",
        "padding": f"each input padded at the bottom and right to multiples of {limits['multiple']} by edge "
                   "replication (torch.nn.functional.pad mode='replicate'), the same for images and maps",
    }
    if manifest.architecture == MT_TW_SMNET:
        pre_doc["tele"] = ("the tele image resized (INTER_AREA when shrinking, else INTER_LINEAR) onto its "
                           "rectangle scaled to the working grid (TeleWideRig.rect_for_size), zeros elsewhere")
    if "sparse" in maps:
        pre_doc["sparse"] = ("the stereo disparity inside the tele rectangle (wide px) sampled on its grid "
                             "(app.fusion.sparse.sample_sparse), resized to the working grid with INTER_NEAREST, "
                             "times scale; NaN (no sample) -> 0; valid = 1 where a sample is finite")
    dense = [n for n in maps if n not in ("sparse", "valid")]
    if dense:
        pre_doc["dense_maps"] = (f"{', '.join(dense)}: wide-frame disparity (wide px, NaN holes) resized to the "
                                 "working grid by app.geometry.resample.resize_map (validity-weighted INTER_AREA "
                                 "when shrinking, else INTER_LINEAR; NaN where < 50 % of the support is valid), "
                                 "times scale; NaN -> 0")
    if pre.prior_completion and "prior" in maps:
        pre_doc["prior_completion"] = pre.prior_completion
    return {
        "format": FORMAT,
        "file": file,
        "onnx_sha256": onnx_sha256,
        "graph": role,
        "opset": OPSET,
        "exporter": {"call": "torch.onnx.export(dynamo=True)", "torch": torch.__version__, "onnx": onnx.__version__},
        "model": {"name": manifest.name, "version": manifest.version, "architecture": manifest.architecture,
                  "profile": manifest.profile, "sha256": manifest.sha256, "weights": "model.safetensors",
                  "licence": manifest.licence},
        "inputs": _describe_inputs(manifest, role),
        "outputs": _describe_outputs(manifest, role),
        "sizes": {**limits, "batch": 1,
                  "rule": f"H and W multiples of {limits['multiple']}, H in [{limits['min_height']}, "
                          f"{MAX_SIDE_PX}], W in [{limits['min_width']}, {MAX_SIDE_PX}]"},
        "normalisation": {
            "image": {"inside_graph": True, "input": "RGB float32 in [0, 1]", "mean": list(cfg["mean"]),
                      "std": list(cfg["std"]), "formula": "(x - mean) / std per channel"},
            "disparity_inputs": {"inside_graph": True, "divide_by": cfg["maxdisp"],
                                 "no_value": 0.0, "non_finite": "replaced by 0 inside the graph"},
        },
        "preprocessing": pre_doc,
        "postprocessing": {
            "crop": "outputs[..., :h, :w] (remove the padding)",
            "disparity": "cv2.resize to (W, H) INTER_LINEAR, divide by scale -> wide px, then max(d, 0)",
            "confidence": "cv2.resize to (W, H) INTER_LINEAR, then clip to [0, 1]",
        },
        "maxdisp_working_px": cfg["maxdisp"],
        "verified": verified,
    }


def _verify(net: nn.Module, manifest: Manifest, role: str, path: Path) -> list[dict[str, Any]]:
    """Run the graph in ONNX Runtime and the network in PyTorch on the check inputs at the smallest size the
    graph accepts and at the trace size; refuse the graph if a disparity differs by more than the tolerance."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = max(1, torch.get_num_threads())
    session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    limits = size_limits(manifest)
    full_role = roles(manifest.architecture, manifest.config)[0]  # the reference computes every output
    wrapper = _wrapper(net, manifest, full_role)
    names = [n for n, _ in graph_inputs(manifest, role)]
    results = []
    for hw in sorted({(limits["min_height"], limits["min_width"]), _TRACE_HW}):
        x = check_inputs(manifest, hw, seed=1)
        with torch.inference_mode():
            ref = dict(zip(_outputs(manifest, full_role), wrapper(*(x[n] for n, _ in _inputs(manifest)))))
        got = session.run(None, {n: x[n].numpy() for n in names})
        diffs = {name: float(np.abs(ref[name].numpy() - value).max())
                 for name, value in zip(_outputs(manifest, role), got)}
        disp = max(v for k, v in diffs.items() if k.endswith("disparity"))
        results.append({"hw": list(hw), "inputs": "app.inference.onnx_export.check_inputs(seed=1)",
                        "max_abs_diff": diffs})
        if not disp <= TOLERANCE_PX:
            raise ModelIntegrityError(f"{path.name}: ONNX Runtime differs from PyTorch by {disp:.4g} px at {hw} "
                                      f"(limit {TOLERANCE_PX}); the graph is refused")
    return results


def write_bundle(net: nn.Module, manifest: Manifest, folder: Path) -> OnnxBundle:
    """Export every graph of ``manifest``'s network into ``folder`` (replaced whole, atomically), each checked
    against PyTorch, with its JSON manifest beside it."""
    import onnx

    folder = Path(folder)
    tmp = folder.with_name(f".{folder.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    net = net.eval()
    t0 = time.perf_counter()
    try:
        all_roles = roles(manifest.architecture, manifest.config)
        # MT-TW-SMNet's single-branch graphs are pruned from the two-branch one; the others export directly
        base_role = all_roles[0]
        base = _export_proto(net, manifest, base_role)
        for role in all_roles:
            proto = base if role == base_role else _prune(
                base, [n for n, _ in graph_inputs(manifest, role)], _outputs(manifest, role))
            proto.doc_string = (f"{manifest.name} {manifest.version} ({role}); weights sha256 {manifest.sha256}; "
                                "see the JSON manifest beside this file")
            stem = graph_stem(manifest.name, role)
            path = tmp / f"{stem}.onnx"
            onnx.save(proto, str(path))
            verified = _verify(net, manifest, role, path)
            meta = graph_manifest(manifest, role, path.name, sha256_file(path), verified)
            (tmp / f"{stem}.json").write_text(json.dumps(meta, indent=2) + "\n")
        bundle = read_bundle(tmp, manifest.name, manifest.architecture, manifest.config, manifest.sha256)
        if bundle is None:
            raise ModelIntegrityError(f"{tmp}: the bundle just written does not read back")
        if folder.exists():
            shutil.rmtree(folder)
        tmp.rename(folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    log.info("exported %s %s to ONNX in %.1f s", manifest.name, manifest.version, time.perf_counter() - t0,
             extra={"folder": str(folder)})
    return read_bundle(folder, manifest.name, manifest.architecture, manifest.config, manifest.sha256)  # type: ignore[return-value]


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive lock beside ``folder``: the web process and every worker may start an export of the same
    model at once; the first exports, the others wait and then find the files."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.with_name(f".{folder.name}.lock"), "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def ensure_bundle(version_dir: Path, manifest: Manifest, net: nn.Module, cache_root: Path | None) -> OnnxBundle:
    """The model's ONNX bundle: shipped, cached, or exported into the cache now (once per weights sha256)."""
    found = find_bundle(version_dir, manifest.name, manifest.architecture, manifest.config, manifest.sha256,
                        cache_root)
    if found is not None:
        return found
    from app.inference.onnx_files import default_cache

    folder = cache_dir(cache_root or default_cache(), manifest.sha256)
    with _locked(folder):
        found = read_bundle(folder, manifest.name, manifest.architecture, manifest.config, manifest.sha256)
        if found is not None:
            return found
        log.info("exporting %s %s to ONNX (once per weights sha256) into %s", manifest.name, manifest.version, folder)
        return write_bundle(net, manifest, folder)


def export_store(store: Path, out: Path | None, names: list[str] | None = None,
                 cache_root: Path | None = None) -> list[OnnxBundle]:
    """``python -m app export onnx``: the newest version of every model (or of ``names``) of ``store``, to
    ``out/<name>/<version>/onnx/`` (``out`` = the store itself ships them with the model), or into the
    cache the service reads when ``out`` is None."""
    from app.inference.model_store import latest_versions, load_network
    from app.inference.onnx_files import default_cache

    found = latest_versions(Path(store))
    unknown = sorted(set(names or []) - set(found))
    if unknown:
        raise KeyError(f"no model {', '.join(unknown)} in {store}; found: {', '.join(sorted(found))}")
    bundles = []
    for name, vdir in found.items():
        if names and name not in names:
            continue
        net, manifest = load_network(vdir)
        if out is None:
            folder = cache_dir(cache_root or default_cache(), manifest.sha256)
        else:
            folder = shipped_dir(Path(out) / manifest.name / manifest.version)
        with _locked(folder):
            bundles.append(write_bundle(net, manifest, folder))
    return bundles


__all__ = ["TOLERANCE_PX", "check_inputs", "ensure_bundle", "export_store", "graph_inputs", "graph_manifest",
           "size_limits", "write_bundle"]
