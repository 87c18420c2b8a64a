"""What one training step feeds each architecture, and what it scores.

A task turns a batch of prepared samples into the network's inputs, exactly as the predictor builds
them at inference, and returns the output the loss and the validation metric read.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from app.fusion.completion import complete_surround, completion_from_record
from app.fusion.scale import MIN_SCALE_PIXELS
from app.geometry import TeleWideRig
from app.nets.outputs import NetOutput
from app.training.config import TrainConfig
from app.training.prepared import check_cache_config

TELE_RATE = 0.20      # the paper's sparse sampling rates, RGBD-SHG-SIDENet
SURROUND_RATE = 0.12


@dataclass
class StepOutput:
    main: NetOutput               # the output scored by validation D1
    extra: NetOutput | None = None  # MT-TW-SMNet's SIDE branch, scored by the loss only


def sparse_samples(source: Tensor, source_valid: Tensor, tele_mask: Tensor, surround: Tensor,
                   generator: torch.Generator) -> tuple[Tensor, Tensor]:
    """Random sparse samples of ``source`` (B, H, W): 20 % of the tele pixels, and 12 % of the surround
    for the batch items where ``surround`` (B,) is True. Returns (sparse (B,1,H,W), valid (B,1,H,W))."""
    u = torch.rand(source.shape, generator=generator, device="cpu").to(source.device)
    rate = torch.where(tele_mask, torch.tensor(TELE_RATE, device=source.device),
                       torch.where(surround[:, None, None], torch.tensor(SURROUND_RATE, device=source.device),
                                   torch.tensor(0.0, device=source.device)))
    valid = (u < rate) & source_valid
    return (source * valid).unsqueeze(1), valid.float().unsqueeze(1)


class Task:
    def __init__(self, cfg: TrainConfig, net: torch.nn.Module, upstream: dict[str, torch.nn.Module] | None = None):
        self.cfg = cfg
        self.net = net
        self.upstream = upstream or {}

    def __call__(self, batch: dict[str, Tensor], generator: torch.Generator) -> StepOutput:
        raise NotImplementedError


class StereoTask(Task):
    """MT-TW-SMNet: wide + W-convention tele; both branches are scored (L_SM + alpha L_SIDE)."""

    def __call__(self, batch, generator):
        out = self.net(batch["wide"], batch["tele_w"], run_sm=True, run_side=True)
        return StepOutput(out.sm, out.side)


def anchor_factors(source: Tensor, source_valid: Tensor, tele_mask: Tensor, reference_px: float) -> Tensor:
    """(B,) per-sample factors k = measured scale / ``reference_px``: the median of ``source`` (B, H, W) over
    its valid tele-FOV pixels, as :func:`app.fusion.scale.measured_scale` measures it in the pipeline; 1 for
    a sample with fewer than MIN_SCALE_PIXELS of them."""
    out = torch.ones(source.shape[0], device=source.device)
    for b in range(source.shape[0]):
        values = source[b][source_valid[b] & tele_mask[b] & (source[b] > 0)]
        if values.numel() >= MIN_SCALE_PIXELS:
            out[b] = torch.quantile(values.float(), 0.5) / reference_px  # numpy's median, as the pipeline's
    return out


def scaled_output(out: NetOutput, k: Tensor) -> NetOutput:
    """The output with every disparity estimate multiplied by the per-sample ``k`` (B,)."""
    kk = k.view(-1, 1, 1)
    return NetOutput(out.disparity * kk, [d * kk for d in out.intermediates], out.confidence)


class SideTask(Task):
    """RGBD-SHG-SIDENet: wide + sparse centre samples (+ validity) (+ the classical completion prior). With
    ``scale_reference_px`` the disparity inputs are divided by each sample's anchor factor and the output
    multiplied back (:func:`anchor_factors`), as the pipeline does for a manifest that records it."""

    def _factors(self, batch) -> Tensor | None:
        if self.cfg.scale_reference_px is None:
            return None
        return anchor_factors(batch["sgbm"], batch["sgbm_valid"], batch["tele_mask"], self.cfg.scale_reference_px)

    def inputs(self, batch, generator) -> dict[str, Tensor]:
        ncfg = self.net.cfg
        kwargs: dict[str, Tensor] = {}
        if getattr(ncfg, "sparse_channel", False):
            if self.cfg.sparse_source == "gt":
                src, src_valid = batch["disparity"], batch["valid"]
            else:
                src, src_valid = batch["sgbm"], batch["sgbm_valid"]
            b = src.shape[0]
            surround = torch.rand(b, generator=generator) < self.cfg.surround_sample_prob
            sparse, valid = sparse_samples(src, src_valid, batch["tele_mask"], surround.to(src.device), generator)
            kwargs["sparse"] = sparse
            if getattr(ncfg, "validity_channel", False):
                kwargs["valid"] = valid
        if getattr(ncfg, "prior_channel", False):
            kwargs["prior"] = batch["completion"].unsqueeze(1)
        k = self._factors(batch)
        if k is not None:
            for name in ("sparse", "prior"):
                if name in kwargs:
                    kwargs[name] = kwargs[name] / k.view(-1, 1, 1, 1)
        return kwargs

    def __call__(self, batch, generator):
        out = self.net(batch["wide"], **self.inputs(batch, generator))
        k = self._factors(batch)
        return StepOutput(out if k is None else scaled_output(out, k))


class FusionTask(Task):
    """SHG-Fusion on the outputs of the trained (frozen) upstream models, fed as the pipeline feeds it.

    With ``stereo_source='learned'`` the stereo map is MT-TW-SMNet's stereo branch; RGBD-SHG-SIDENet samples
    it in the tele FOV and, when it has a prior channel, gets the classical completion of that centre (computed
    here per sample, with the cache's completion settings, exactly as the pipeline does). With ``'classical'``
    the stereo map is the classical completion of SGBM (the pipeline's ``shg``/``full`` with stereo=classical)
    and RGBD-SHG-SIDENet samples SGBM's centre; no MT-TW-SMNet is needed. ``'mixed'`` draws one of the two per
    step, so that one shipped fusion model serves both stereo sources.
    """

    def __init__(self, cfg: TrainConfig, net: torch.nn.Module, upstream: dict[str, torch.nn.Module] | None = None):
        super().__init__(cfg, net, upstream)
        self.completion = completion_from_record(check_cache_config(Path(cfg.data.cache_dir))["completion"])

    def _source(self, generator: torch.Generator) -> str:
        if self.cfg.stereo_source != "mixed":
            return self.cfg.stereo_source
        return "learned" if float(torch.rand((), generator=generator)) < 0.5 else "classical"

    def _completion_of(self, centre: Tensor, confidence: Tensor, batch: dict[str, Tensor]) -> Tensor:
        """(B, H, W) classical completion of a (B, H, W) centre estimate (and its confidence) inside each
        sample's tele rect."""
        out = []
        for b in range(centre.shape[0]):
            x0, y0, x1, y1 = batch["tele_rect"][b].tolist()
            # only the rect matters here; a training crop may cut it, so no tele aspect is implied
            rig = TeleWideRig.from_rect(tuple(centre.shape[-2:]), (x0, y0, x1, y1), tele_hw=(y1 - y0, x1 - x0))
            wide = (batch["wide"][b].permute(1, 2, 0).cpu().numpy() * 255).round().astype(np.uint8)
            c = np.where(rig.tele_mask(), centre[b].cpu().numpy(), np.nan).astype(np.float32)
            filled, _ = complete_surround(wide, c, confidence[b].cpu().numpy(), rig, self.completion)
            out.append(torch.from_numpy(filled))
        return torch.stack(out).to(centre.device)

    def __call__(self, batch, generator):
        side = self.upstream["rgbd-shg-sidenet"]
        tele = batch["tele_mask"]
        source = self._source(generator)
        with torch.no_grad():
            if source == "learned":
                out = self.upstream["mt-tw-smnet"](batch["wide"], batch["tele_w"], run_sm=True, run_side=False).sm
                sm, sm_conf = out.disparity, out.confidence
                centre, centre_valid = sm, tele
            else:
                sm = batch["completion"]
                centre, centre_valid = batch["sgbm"], batch["sgbm_valid"] & tele
            no_surround = torch.zeros(sm.shape[0], dtype=torch.bool, device=sm.device)
            sparse, valid = sparse_samples(centre, centre_valid, tele, no_surround, generator)
            kwargs = {"sparse": sparse}
            if getattr(side.cfg, "validity_channel", False):
                kwargs["valid"] = valid
            if getattr(side.cfg, "prior_channel", False):
                prior = self._completion_of(centre, sm_conf, batch) if source == "learned" else batch["completion"]
                kwargs["prior"] = prior.unsqueeze(1)
            rgbd = side(batch["wide"], **kwargs).disparity
        image = batch["wide"] if self.net.cfg.image_channel else None
        return StepOutput(self.net(rgbd.unsqueeze(1), sm.unsqueeze(1), image=image))


TASKS = {"mt-tw-smnet": StereoTask, "rgbd-shg-sidenet": SideTask, "shg-fusion": FusionTask}
