"""How a predictor runs its network: the PyTorch module itself, or its ONNX graphs in ONNX Runtime.

:class:`app.inference.predictor.Predictor` calls ``self.net(...)`` and reads typed outputs. The ONNX
Runtime engines here have the same call signatures as the networks' ``forward`` and return the same
:class:`~app.nets.outputs.NetOutput` / :class:`~app.nets.outputs.MTOutput` (``intermediates`` holds the
final estimate only: the graphs export what the service reads), so the predictor, the pipeline, the
evaluation and the benchmarks run unchanged on either backend.

An input size outside a graph's range (docs/onnx.md; for the shipped models, a wide image flatter than
about 3.4:1 at the 384-px working width) runs on the PyTorch network, which the engine keeps for that, and
says so once in the log.
"""

from __future__ import annotations

import logging

import numpy as np
import torch
from torch import Tensor, nn

from app.inference.model_store import Manifest
from app.inference.modes import MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION
from app.inference.onnx_files import OnnxBundle, OnnxGraph
from app.nets.outputs import MTOutput, NetOutput

log = logging.getLogger(__name__)

BACKENDS = ("torch", "onnxruntime")


def backend_of(net: object) -> str:
    """"onnxruntime" for an engine of this module, "torch" for a network module."""
    return getattr(net, "backend", "torch")


class _Session:
    """One graph in an ONNX Runtime session on the CPU, ``threads`` intra-op threads, no spinning.

    Spinning is off because a request alternates network stages with OpenCV and NumPy ones, during which
    spinning ORT threads would take the cores those need (torch's OpenMP pool waits passively for the same
    reason: app.inference.cpu_budget)."""

    def __init__(self, graph: OnnxGraph, threads: int) -> None:
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self.graph = graph
        self.session = ort.InferenceSession(str(graph.path), opts, providers=["CPUExecutionProvider"])
        self.inputs = [i.name for i in self.session.get_inputs()]
        self.outputs = [o.name for o in self.session.get_outputs()]

    def __call__(self, feeds: dict[str, Tensor]) -> dict[str, Tensor]:
        arrays = {n: np.ascontiguousarray(feeds[n].detach().to(torch.float32).numpy()) for n in self.inputs}
        return {n: torch.from_numpy(v) for n, v in zip(self.outputs, self.session.run(None, arrays))}


def _map4(x: Tensor) -> Tensor:
    """(B, H, W) or (B, 1, H, W) -> (B, 1, H, W), as the graphs take maps."""
    return x.unsqueeze(1) if x.dim() == 3 else x


def _net_output(out: dict[str, Tensor], prefix: str = "") -> NetOutput:
    d = out[f"{prefix}disparity"]
    return NetOutput(disparity=d, intermediates=[d], confidence=out[f"{prefix}confidence"])


class _OnnxEngine:
    backend = "onnxruntime"

    def __init__(self, bundle: OnnxBundle, fallback: nn.Module, threads: int | None = None) -> None:
        threads = threads or max(1, torch.get_num_threads())
        self.bundle = bundle
        self.sessions = {role: _Session(g, threads) for role, g in bundle.graphs.items()}
        self.fallback = fallback.eval()
        self._warned: set[tuple[int, int]] = set()

    def _accepts(self, role: str, hw: tuple[int, int]) -> bool:
        if self.sessions[role].graph.accepts(hw):
            return True
        if hw not in self._warned:
            self._warned.add(hw)
            g = self.sessions[role].graph
            log.warning("input %dx%d (HxW) is outside the ONNX graph %s (%s); PyTorch runs it", hw[0], hw[1],
                        g.path.name, g.manifest["sizes"]["rule"])
        return False


class OnnxMTTWSMNet(_OnnxEngine):
    """MT-TW-SMNet in ONNX Runtime: ``__call__(left, right=None, run_sm=True, run_side=True) -> MTOutput``.
    Runs the graph with exactly the branches asked for (both share one feature extractor pass)."""

    def __call__(self, left: Tensor, right: Tensor | None = None, run_sm: bool = True,
                 run_side: bool = True) -> MTOutput:
        want_side = run_side and "side" in self.sessions
        if not (run_sm or want_side):
            return MTOutput(sm=None, side=None)
        role = "sm_side" if run_sm and want_side else ("sm" if run_sm else "side")
        hw = (left.shape[-2], left.shape[-1])
        if (run_sm and (right is None or right.shape != left.shape)) or not self._accepts(role, hw):
            return self.fallback(left, right, run_sm=run_sm, run_side=run_side)  # it also raises the errors
        out = self.sessions[role]({"left": left, "right": right} if run_sm else {"left": left})
        return MTOutput(sm=_net_output(out, "sm_") if run_sm else None,
                        side=_net_output(out, "side_") if want_side else None)


class OnnxSIDENet(_OnnxEngine):
    """RGBD-SHG-SIDENet in ONNX Runtime: ``__call__(image, sparse=None, valid=None, prior=None) -> NetOutput``."""

    def __call__(self, image: Tensor, sparse: Tensor | None = None, valid: Tensor | None = None,
                 prior: Tensor | None = None) -> NetOutput:
        session = self.sessions["main"]
        given = {"sparse": sparse, "valid": valid, "prior": prior}
        if "valid" in session.inputs and valid is None and sparse is not None:
            given["valid"] = (torch.isfinite(sparse) & (sparse > 0)).float()  # the network's own default
        wanted = set(session.inputs) - {"image"}
        hw = (image.shape[-2], image.shape[-1])
        if any(given[n] is None for n in wanted) or any(given[n] is not None for n in set(given) - wanted) \
                or not self._accepts("main", hw):
            return self.fallback(image, sparse=sparse, valid=valid, prior=prior)
        feeds = {"image": image, **{n: _map4(given[n]) for n in wanted}}  # type: ignore[arg-type]
        return _net_output(session(feeds))


class OnnxSHGFusion(_OnnxEngine):
    """SHG-Fusion in ONNX Runtime: ``__call__(disp_a, disp_b, image=None) -> NetOutput``."""

    def __call__(self, disp_a: Tensor, disp_b: Tensor, image: Tensor | None = None) -> NetOutput:
        session = self.sessions["main"]
        hw = (disp_a.shape[-2], disp_a.shape[-1])
        if (image is None) == ("image" in session.inputs) or not self._accepts("main", hw):
            return self.fallback(disp_a, disp_b, image=image)
        feeds = {"disp_a": _map4(disp_a), "disp_b": _map4(disp_b)}
        if image is not None:
            feeds["image"] = image
        return _net_output(session(feeds))


_ENGINES = {MT_TW_SMNET: OnnxMTTWSMNet, RGBD_SIDENET: OnnxSIDENet, SHG_FUSION: OnnxSHGFusion}


def onnx_engine(manifest: Manifest, bundle: OnnxBundle, net: nn.Module, threads: int | None = None) -> _OnnxEngine:
    """The ONNX Runtime engine of ``manifest``'s architecture over ``bundle``; ``net`` runs sizes the graphs
    do not take. ``threads``: intra-op threads, default torch's (the worker's limit)."""
    return _ENGINES[manifest.architecture](bundle, net, threads)


__all__ = ["BACKENDS", "OnnxMTTWSMNet", "OnnxSHGFusion", "OnnxSIDENet", "backend_of", "onnx_engine"]
