"""Building blocks shared by every network, defined once.

* :class:`ConvBnReLU`: conv + batch norm (+ ReLU), 2D or 3D, "same" padding.
* :class:`BasicBlock`: PSMNet's residual block with dilation (no ReLU after the addition, as PSMNet).
* :class:`Hourglass` / :class:`StackedHourglass`: PSMNet's ``stackhourglass`` cost aggregation, in 2D or
  3D, with any number of hourglasses and one classifier per hourglass whose logits are summed
  cumulatively (PSMNet's ``cost2 = classif2(out2) + cost1``).
* :class:`SoftArgmax`: the paper's classification-based regression (Eq. 2), ``d = sum_j v_j p_j`` over
  fixed bin values, plus the confidence of the estimate.

Shapes: 2D tensors are (B, C, H, W); 3D cost volumes are (B, C, H, W, D), disparity last (see
:mod:`app.nets.cost_volume` for why).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from app.nets.config import SerializableConfig
from app.nets.outputs import NetOutput

# Networks run their hourglasses on 1/4-resolution maps and an hourglass halves them twice, so inputs
# must be multiples of 4 * 4 = 16 pixels (and 3D volumes need D/4 divisible by 4, i.e. maxdisp % 16).
HOURGLASS_MULTIPLE = 16

_CONV = {2: nn.Conv2d, 3: nn.Conv3d}
_DECONV = {2: nn.ConvTranspose2d, 3: nn.ConvTranspose3d}
_BN = {2: nn.BatchNorm2d, 3: nn.BatchNorm3d}


def check_multiples(owner: str, maxdisp: int, input_multiple: int) -> None:
    """Refuse a config whose max disparity or input multiple the hourglasses cannot divide."""
    if maxdisp < HOURGLASS_MULTIPLE or maxdisp % HOURGLASS_MULTIPLE:
        raise ValueError(f"{owner}: maxdisp must be a positive multiple of {HOURGLASS_MULTIPLE}, "
                         f"got {maxdisp}")
    if input_multiple < HOURGLASS_MULTIPLE or input_multiple % HOURGLASS_MULTIPLE:
        raise ValueError(f"{owner}: input_multiple must be a multiple of {HOURGLASS_MULTIPLE}, "
                         f"got {input_multiple}")


def _check_dims(dims: int) -> None:
    if dims not in _CONV:
        raise ValueError(f"dims must be 2 or 3, got {dims}")


class ConvBnReLU(nn.Sequential):
    """Conv (no bias, the BN has one) + BatchNorm + optional ReLU, spatial size kept for stride 1.

    Padding is ``dilation * (kernel // 2)`` so a dilated 3x3 conv keeps the size, as PSMNet's ``convbn``.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel: int = 3, stride: int = 1,
                 dilation: int = 1, dims: int = 2, relu: bool = True) -> None:
        _check_dims(dims)
        layers: list[nn.Module] = [
            _CONV[dims](in_channels, out_channels, kernel, stride=stride,
                        padding=dilation * (kernel // 2), dilation=dilation, bias=False),
            _BN[dims](out_channels),
        ]
        if relu:
            layers.append(nn.ReLU(inplace=True))
        super().__init__(*layers)


class BasicBlock(nn.Module):
    """PSMNet's residual block: conv-bn-relu, conv-bn, plus the (projected) input. 2D only.

    A 1x1 conv-bn projects the shortcut when the stride or the channel count changes.
    """

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1, dilation: int = 1) -> None:
        super().__init__()
        self.body = nn.Sequential(
            ConvBnReLU(in_channels, out_channels, 3, stride, dilation),
            ConvBnReLU(out_channels, out_channels, 3, 1, dilation, relu=False),
        )
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or in_channels != out_channels:
            self.shortcut = ConvBnReLU(in_channels, out_channels, 1, stride, relu=False)

    def forward(self, x: Tensor) -> Tensor:
        return self.body(x) + self.shortcut(x)


class _DeconvBn(nn.Sequential):
    """Transposed conv that exactly doubles every spatial size, + BatchNorm."""

    def __init__(self, in_channels: int, out_channels: int, dims: int) -> None:
        super().__init__(
            _DECONV[dims](in_channels, out_channels, 3, stride=2, padding=1, output_padding=1, bias=False),
            _BN[dims](out_channels),
        )


class Hourglass(nn.Module):
    """PSMNet's hourglass: two stride-2 levels down (channels x2), two transposed convs back up.

    Every spatial size of the input (including D for 3D) must be divisible by 4.
    ``forward(x, presqu, postsqu)`` returns ``(out, pre, post)``: ``pre`` is the 1/2-resolution
    feature after the first level, ``post`` the 1/2-resolution feature on the way up; the stack wires
    them between hourglasses exactly as PSMNet.
    """

    def __init__(self, channels: int, dims: int) -> None:
        super().__init__()
        _check_dims(dims)
        c2 = 2 * channels
        self.down1 = ConvBnReLU(channels, c2, 3, 2, dims=dims)
        self.conv2 = ConvBnReLU(c2, c2, 3, 1, dims=dims, relu=False)
        self.down2 = ConvBnReLU(c2, c2, 3, 2, dims=dims)
        self.conv4 = ConvBnReLU(c2, c2, 3, 1, dims=dims)
        self.up1 = _DeconvBn(c2, c2, dims)
        self.up2 = _DeconvBn(c2, channels, dims)

    def forward(self, x: Tensor, presqu: Tensor | None, postsqu: Tensor | None
                ) -> tuple[Tensor, Tensor, Tensor]:
        pre = self.conv2(self.down1(x))
        pre = F.relu(pre if postsqu is None else pre + postsqu, inplace=True)
        out = self.conv4(self.down2(pre))
        post = self.up1(out)
        post = F.relu(post + (pre if presqu is None else presqu), inplace=True)
        return self.up2(post), pre, post


@dataclass(frozen=True)
class StackConfig(SerializableConfig):
    """A stacked-hourglass aggregation.

    channels:      width at the input resolution (the hourglass doubles it at 1/2 and 1/4).
    num_stacks:    number of hourglasses = number of intermediate outputs (PSMNet: 3).
    pre_residual:  PSMNet's ``dres1`` (two convs with a skip) after the two input convs ``dres0``.
    """

    channels: int = 32
    num_stacks: int = 3
    pre_residual: bool = True

    def __post_init__(self) -> None:
        if self.channels < 1 or self.num_stacks < 1:
            raise ValueError("StackConfig: channels and num_stacks must be >= 1")


class StackedHourglass(nn.Module):
    """PSMNet's cost aggregation in 2D or 3D: input convs, hourglasses, one classifier each.

    forward(x: (B, in_channels, *S)) -> list of ``num_stacks`` logits (B, out_channels, *S), where
    logits ``i`` is the sum of classifiers ``0..i`` (each hourglass refines the previous estimate).
    Every size in S must be divisible by 4.
    """

    def __init__(self, cfg: StackConfig, in_channels: int, out_channels: int, dims: int) -> None:
        super().__init__()
        c = cfg.channels
        self.dres0 = nn.Sequential(ConvBnReLU(in_channels, c, dims=dims), ConvBnReLU(c, c, dims=dims))
        self.dres1: nn.Module | None = None
        if cfg.pre_residual:
            self.dres1 = nn.Sequential(ConvBnReLU(c, c, dims=dims), ConvBnReLU(c, c, dims=dims, relu=False))
        self.hourglasses = nn.ModuleList(Hourglass(c, dims) for _ in range(cfg.num_stacks))
        self.classifiers = nn.ModuleList(
            nn.Sequential(ConvBnReLU(c, c, dims=dims), _CONV[dims](c, out_channels, 3, padding=1, bias=False))
            for _ in range(cfg.num_stacks)
        )

    def forward(self, x: Tensor) -> list[Tensor]:
        cost0 = self.dres0(x)
        if self.dres1 is not None:
            cost0 = self.dres1(cost0) + cost0
        out, first_pre, prev_post = cost0, None, None
        logits: list[Tensor] = []
        for hourglass, classifier in zip(self.hourglasses, self.classifiers):
            # PSMNet feeds every later hourglass the *first* one's `pre` and the previous one's `post`.
            out, pre, prev_post = hourglass(out, first_pre, prev_post)
            first_pre = pre if first_pre is None else first_pre
            out = out + cost0
            step = classifier(out)
            logits.append(step if not logits else logits[-1] + step)
        return logits


class SoftArgmax(nn.Module):
    """Classification-based regression over fixed, uniformly spaced bin values (paper Eq. 2).

    ``bins``: (K,) values in pixels. :meth:`uniform` gives disparity bins ``0, s, 2s, ...`` with
    ``s = max_value / K`` (PSMNet's 0-based ``0..D-1`` when K = D: the cost volume's shift j *is*
    disparity j, which is why we do not use the paper's 1..D); :meth:`signed` gives residual bins
    evenly spaced over ``[-half_range, +half_range]``.

    The bin values are a non-persistent buffer: they follow ``.to(device)`` but are rebuilt from the
    config, not stored in the weights.
    """

    bins: Tensor

    def __init__(self, bin_values: Sequence[float] | Tensor) -> None:
        super().__init__()
        bins = torch.as_tensor(bin_values, dtype=torch.float32).flatten()
        if bins.numel() < 2:
            raise ValueError("SoftArgmax needs at least 2 bins")
        steps = bins[1:] - bins[:-1]
        if not torch.allclose(steps, steps[0].expand_as(steps), rtol=1e-4, atol=1e-6) or steps[0] <= 0:
            raise ValueError("SoftArgmax bins must be increasing and uniformly spaced")
        self.bin_width = float(steps[0])
        self.register_buffer("bins", bins, persistent=False)

    @classmethod
    def uniform(cls, num_bins: int, max_value: float) -> SoftArgmax:
        """Bins ``j * max_value / num_bins`` for j = 0..num_bins-1, i.e. [0, max_value)."""
        return cls(torch.arange(num_bins, dtype=torch.float32) * (max_value / num_bins))

    @classmethod
    def signed(cls, num_bins: int, half_range: float) -> SoftArgmax:
        """Bins evenly spaced over [-half_range, +half_range] (both ends included)."""
        return cls(torch.linspace(-half_range, half_range, num_bins))

    @property
    def num_bins(self) -> int:
        return self.bins.numel()

    def forward(self, logits: Tensor) -> tuple[Tensor, Tensor]:
        """logits (B, K, H, W) -> (expected bin value (B, H, W) in px, probabilities (B, K, H, W))."""
        if logits.shape[1] != self.num_bins:
            raise ValueError(f"expected {self.num_bins} bins in dim 1, got {tuple(logits.shape)}")
        if logits.dim() == 4 and logits.is_contiguous(memory_format=torch.channels_last):
            # Channels-last logits (a network whose convolutions run channels-last, as the torch backend
            # serves them) hold the bins innermost: softmax and the sum over the last dim of the (B, H, W, K)
            # view read them in order, where softmax along dim 1 of the strided tensor took twice as long
            # (6.4 against 3.0 ms for 48 bins at 128x384, 2 CPU cores). prob keeps its (B, K, H, W) shape.
            prob_last = torch.softmax(logits.permute(0, 2, 3, 1), dim=-1)
            return prob_last @ self.bins, prob_last.permute(0, 3, 1, 2)
        prob = torch.softmax(logits, dim=1)
        # A broadcast multiply-sum along dim 1, not einsum: einsum lowers to bmm over a transposed copy
        # of the full-resolution volume, and its backward copies it back (~1.7x slower fwd + bwd).
        value = (prob * self.bins.view(1, -1, 1, 1)).sum(dim=1)
        return value, prob

    def confidence(self, prob: Tensor, value: Tensor) -> Tensor:
        """Probability mass of bins within one bin width of ``value``: (B, K, H, W), (B, H, W) -> (B, H, W).

        In [0, 1]; near 1 for a peaked distribution at the estimate, low for a flat or multi-modal one
        (where the expectation sits between modes).
        """
        # Bins are uniform, so the bins within one width of u (the fractional bin index of value) are
        # among floor(u)-1 .. floor(u)+2: gather those 4 instead of comparing all K bins.
        u = (value - self.bins[0]) / self.bin_width
        offsets = torch.arange(-1, 3, device=value.device).view(1, 4, 1, 1)
        idx = torch.floor(u).long().unsqueeze(1) + offsets
        near = (idx >= 0) & (idx < self.num_bins) & ((idx - u.unsqueeze(1)).abs() <= 1 + 1e-4)
        mass = prob.gather(1, idx.clamp(0, self.num_bins - 1)) * near
        return mass.sum(dim=1).clamp(0.0, 1.0)

    def upsample(self, logits: Tensor, hw: tuple[int, int]) -> Tensor:
        """Low-resolution logits -> (B, K, H, W) at the output size ``hw``.

        (B, 1, h, w, d) cost volumes are up-sampled trilinearly to (H, W, K) (PSMNet); (B, K, h, w) maps
        bilinearly to (H, W). The trilinear case is computed separably, first along d at low resolution
        and then bilinearly in (H, W) with the K bins as channels: the result equals one trilinear call
        (linear interpolation is separable) but lands directly in the (B, K, H, W) layout the softmax
        wants, instead of needing a transposed copy of the full-resolution volume.
        """
        if logits.dim() == 5:
            b, c, h, w, d = logits.shape
            if c != 1:
                raise ValueError(f"a 3D cost volume must have 1 channel, got {tuple(logits.shape)}")
            along_d = F.interpolate(logits.reshape(b, h * w, d), size=self.num_bins, mode="linear",
                                    align_corners=False)
            # contiguous() at low resolution: bilinear keeps a permuted (channels-last) input's layout.
            logits = along_d.view(b, h, w, self.num_bins).permute(0, 3, 1, 2).contiguous()
        elif logits.dim() != 4 or logits.shape[1] != self.num_bins:
            raise ValueError(f"expected (B, {self.num_bins}, h, w) or (B, 1, h, w, d) logits, "
                             f"got {tuple(logits.shape)}")
        return F.interpolate(logits, size=hw, mode="bilinear", align_corners=False)

    def regress(self, logits: Sequence[Tensor], hw: tuple[int, int], offset: Tensor | None = None
                ) -> NetOutput:
        """One estimate per logits tensor, at (H, W) = ``hw``; confidence of the last one.

        offset: (B, H, W) in pixels, added to every estimate (residual prediction); None for direct.

        In eval mode only the last (finest) estimate is computed and ``intermediates`` holds it alone, as
        the ONNX graphs' outputs do: the earlier stacks' estimates are there for the training loss, and
        each costs a full-resolution upsampling, softmax and sum over the bins (on a 1242x375 ``full``
        request those were 16 of the networks' 108 ms, 2 CPU cores).
        """
        if not logits:
            raise ValueError("regress needs at least one logits tensor")
        if not self.training:
            logits = logits[-1:]
        estimates: list[Tensor] = []
        for i, lg in enumerate(logits):
            value, prob = self(self.upsample(lg, hw))
            if i == len(logits) - 1:
                conf = self.confidence(prob, value)
            estimates.append(value if offset is None else value + offset)
        return NetOutput(disparity=estimates[-1], intermediates=estimates, confidence=conf)
