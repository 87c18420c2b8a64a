"""Batch norms folded into the convolutions before them, for serving.

In eval mode a BatchNorm after a convolution is an affine map per output channel, so it can be folded
into the convolution's weights and bias (``y = gamma * (conv(x) - mean) / sqrt(var + eps) + beta``). The
folded network computes the same function in one pass over each activation instead of two, and the
service's networks call fewer modules: on a 1242x375 ``full`` request (2 cores) RGBD-SHG-SIDENet and
SHG-Fusion together took about 8 ms less. The outputs differ from the unfolded network's by float
rounding only (at most 2e-4 px on the validation pairs; ``tests/nets/test_folding.py``).

Only a convolution followed by its BatchNorm in the same ``nn.Sequential`` is folded (``ConvBnReLU``,
the transposed ``_DeconvBn``, EfficientNet-Lite's ``_conv_bn``): that is where this code base puts them.
A folded network is for inference: its batch norms are gone, so it cannot be trained or exported as the
weights in the store (the ONNX export reads the unfolded module).
"""

from __future__ import annotations

from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

_CONVS = (nn.Conv1d, nn.Conv2d, nn.Conv3d)
_TRANSPOSED = (nn.ConvTranspose1d, nn.ConvTranspose2d, nn.ConvTranspose3d)
_NORMS = (nn.BatchNorm1d, nn.BatchNorm2d, nn.BatchNorm3d)


def fold_batch_norms(net: nn.Module) -> nn.Module:
    """Fold every BatchNorm that directly follows a convolution in an ``nn.Sequential`` of ``net`` (in
    place; the net must be in eval mode) and return ``net``. The BatchNorm's place holds an Identity, so
    the module names stay as they were."""
    if net.training:
        raise ValueError("fold_batch_norms needs a network in eval mode (it folds the running statistics)")
    for module in net.modules():
        if not isinstance(module, nn.Sequential):
            continue
        names = list(module._modules)
        for first, second in zip(names, names[1:]):
            conv, norm = module._modules[first], module._modules[second]
            norm_after_conv = isinstance(conv, _CONVS + _TRANSPOSED) and isinstance(norm, _NORMS)
            if norm_after_conv and norm.track_running_stats:
                transposed = isinstance(conv, _TRANSPOSED)
                module._modules[first] = fuse_conv_bn_eval(conv, norm, transpose=transposed)
                module._modules[second] = nn.Identity()
    return net
