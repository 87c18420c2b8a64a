"""Thin inference wrappers around one network: preprocess, forward under inference_mode, postprocess.

A predictor owns the preprocessing its manifest states: the wide image is resized to the working width,
disparity inputs are converted to working pixels, everything is padded to the input multiple, and
outputs come back unpadded, resized to the wide image and in wide pixels. The pipeline, the evaluation
CLI and the benchmarks all go through these objects, so a model is always fed the way it was trained.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from app.fusion.scale import anchor_factor
from app.geometry import InputPadder, RigError, TeleWideRig
from app.geometry.conventions import place_in_wide_frame
from app.geometry.work_grid import resize_image, to_work_map, to_work_samples, work_hw, work_scale
from app.inference.model_store import Manifest


@dataclass(frozen=True)
class MapEstimate:
    """A dense estimate in the wide frame: disparity (H, W) float32 wide px and confidence (H, W) in [0, 1]."""

    disparity: np.ndarray
    confidence: np.ndarray


def image_tensor(image: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 RGB -> (1, 3, H, W) float32 in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float().div_(255.0).unsqueeze(0)


def map_tensor(values: np.ndarray) -> torch.Tensor:
    """(H, W) float32 -> (1, 1, H, W), NaN replaced by 0 (the networks' 'no value')."""
    return torch.from_numpy(np.nan_to_num(np.asarray(values, np.float32), nan=0.0)).unsqueeze(0).unsqueeze(0)


class Predictor:
    """One loaded network with its manifest's preprocessing."""

    def __init__(self, net: torch.nn.Module, manifest: Manifest) -> None:
        """``net``: the network module, or an ONNX Runtime engine of :mod:`app.inference.engines` with the
        same call signature and outputs (the backend seam)."""
        self.net = net.eval() if isinstance(net, torch.nn.Module) else net
        self.manifest = manifest
        self.pre = manifest.preprocessing

    @property
    def backend(self) -> str:
        """"torch" or "onnxruntime": what runs the network."""
        return getattr(self.net, "backend", "torch")

    @property
    def tag(self) -> str:
        return f"{self.manifest.name}@{self.manifest.version}"

    # -- sizes ------------------------------------------------------------------------------------
    def work_hw(self, wide_hw: tuple[int, int]) -> tuple[int, int]:
        return work_hw(wide_hw, self.pre.work_width)

    def _scale(self, wide_hw: tuple[int, int]) -> float:
        return work_scale(wide_hw, self.pre.work_width)

    def _anchor(self, scale_px: float | None, s: float) -> float:
        """The factor between the scene's scale at the working size and the one the network was trained
        at (1 for a network that is not anchored, or a scene with no measured scale)."""
        return anchor_factor(None if scale_px is None else scale_px * s, self.pre.scale_reference_px)

    def _finish(self, out, hw_work: tuple[int, int], padder: InputPadder, wide_hw: tuple[int, int],
                scale: float) -> MapEstimate:
        disp = padder.unpad(out.disparity)[0].float().numpy()
        conf = padder.unpad(out.confidence)[0].float().numpy()
        H, W = wide_hw
        # a residual head may step slightly below zero; a negative disparity has no meaning
        disp = np.maximum(cv2.resize(disp, (W, H), interpolation=cv2.INTER_LINEAR) / np.float32(scale), 0)
        conf = cv2.resize(conf, (W, H), interpolation=cv2.INTER_LINEAR)
        return MapEstimate(disp.astype(np.float32), np.clip(conf, 0, 1).astype(np.float32))

    # -- the three network kinds --------------------------------------------------------------------
    @torch.inference_mode()
    def stereo_and_side(self, wide: np.ndarray, tele: np.ndarray, rig: TeleWideRig, run_sm: bool = True,
                        run_side: bool = True) -> tuple[MapEstimate | None, MapEstimate | None]:
        """MT-TW-SMNet in the W convention; the shared extractor runs once for both branches."""
        wide_hw = wide.shape[:2]
        hw = self.work_hw(wide_hw)
        s = self._scale(wide_hw)
        if tele.shape[:2] != tuple(rig.tele_hw):
            raise RigError(f"tele image is {tele.shape[1]}x{tele.shape[0]}, the rig expects "
                           f"{rig.tele_hw[1]}x{rig.tele_hw[0]}")
        left = image_tensor(resize_image(wide, hw))
        right = image_tensor(place_in_wide_frame(tele, hw, rig.rect_for_size(hw)))
        padder = InputPadder(hw, self.pre.input_multiple)
        left, right = padder.pad(left, right)
        out = self.net(left, right, run_sm=run_sm, run_side=run_side)
        sm = self._finish(out.sm, hw, padder, wide_hw, s) if out.sm is not None else None
        side = self._finish(out.side, hw, padder, wide_hw, s) if out.side is not None else None
        return sm, side

    @torch.inference_mode()
    def side_net(self, wide: np.ndarray, sparse: np.ndarray | None = None, valid: np.ndarray | None = None,
                 prior: np.ndarray | None = None, scale_px: float | None = None) -> MapEstimate:
        """RGBD-SHG-SIDENet. ``sparse``/``prior`` are wide-frame disparities in wide px (NaN = none);
        ``valid`` marks the sparse samples. They are resampled here to the working grid. ``scale_px`` is the
        scene's measured scale (wide px, :func:`app.fusion.scale.measured_scale`): a network whose manifest
        has a ``scale_reference_px`` gets its inputs normalised by it and its output brought back."""
        wide_hw = wide.shape[:2]
        hw = self.work_hw(wide_hw)
        s = self._scale(wide_hw)
        k = self._anchor(scale_px, s)
        padder = InputPadder(hw, self.pre.input_multiple)
        inputs = [image_tensor(resize_image(wide, hw))]
        extra = {}
        if sparse is not None:
            sp = to_work_samples(np.where(valid, sparse, np.nan), hw, s)
            extra["sparse"] = map_tensor(sp / np.float32(k))
            extra["valid"] = map_tensor(np.isfinite(sp).astype(np.float32))
        if prior is not None:
            extra["prior"] = map_tensor(to_work_map(prior, hw, s) / np.float32(k))
        padded = padder.pad(*inputs, *extra.values())
        out = self.net(padded[0], **dict(zip(extra.keys(), padded[1:])))
        return self._finish(out, hw, padder, wide_hw, s / k)

    @torch.inference_mode()
    def fuse(self, disp_a: np.ndarray, disp_b: np.ndarray, wide: np.ndarray,
             scale_px: float | None = None) -> MapEstimate:
        """SHG-Fusion of two wide-frame disparity maps (wide px), optionally guided by the wide image;
        ``scale_px`` anchors them as in :meth:`side_net`."""
        wide_hw = wide.shape[:2]
        hw = self.work_hw(wide_hw)
        s = self._scale(wide_hw)
        k = self._anchor(scale_px, s)
        padder = InputPadder(hw, self.pre.input_multiple)
        a, b, img = padder.pad(map_tensor(to_work_map(disp_a, hw, s) / np.float32(k)),
                               map_tensor(to_work_map(disp_b, hw, s) / np.float32(k)),
                               image_tensor(resize_image(wide, hw)))
        out = self.net(a, b, image=img if self.manifest.config.get("image_channel") else None)
        return self._finish(out, hw, padder, wide_hw, s / k)
