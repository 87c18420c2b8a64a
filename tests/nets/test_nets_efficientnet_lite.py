"""EfficientNet-Lite0: the key mapping of the published weights, TF-SAME padding, and the encoder inside
RGBD-SHG-SIDENet. The weights test classifies real photographs, which only works if every key landed in
the right place with the right normalisation."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from skimage import data

from app.nets.efficientnet_lite import (
    LITE0_MEAN,
    LITE0_STD,
    EfficientNetLite0,
    Lite0Encoder,
    TFSamePadConv,
    imagenet_state_dict,
    load_imagenet,
    map_lite0_keys,
)
from app.nets.registry import build_network

# ImageNet-1k class indices: 281-285 are domestic cats (285 Egyptian cat), 967 espresso, 968 cup.
CATS, COFFEE = set(range(281, 286)), {967, 968, 504}


def _photo(img) -> torch.Tensor:
    x = torch.from_numpy(img).permute(2, 0, 1)[None].float() / 255
    x = F.interpolate(x, size=(224, 224), mode="bilinear", antialias=True, align_corners=False)
    return (x - torch.tensor(LITE0_MEAN).view(1, 3, 1, 1)) / torch.tensor(LITE0_STD).view(1, 3, 1, 1)


def test_pretrained_weights_classify_real_photographs():
    net = EfficientNetLite0().eval()
    load_imagenet(net)
    with torch.inference_mode():
        for img, classes in ((data.chelsea(), CATS), (data.coffee(), COFFEE)):
            p = net(_photo(img)).softmax(1)[0]
            assert int(p.argmax()) in classes
            assert float(p.max()) > 0.5


def test_mapping_covers_every_key_and_refuses_unknown_ones():
    weights = imagenet_state_dict()
    assert set(weights) == set(EfficientNetLite0().state_dict())
    with pytest.raises(KeyError, match="unexpected key"):
        map_lite0_keys({"_blocks.0._se_reduce.weight": torch.zeros(1)})
    assert map_lite0_keys({"_blocks.3._bn1.weight": torch.ones(2)}).keys() == {"blocks.3.depthwise.1.weight"}


def test_encoder_loads_a_prefix_of_the_classifier():
    enc, full = Lite0Encoder(num_stages=5), EfficientNetLite0()
    load_imagenet(enc)
    load_imagenet(full)
    for k, v in enc.state_dict().items():
        assert torch.equal(v, full.state_dict()[k])
    outs = enc(torch.zeros(1, 3, 64, 96))
    assert [tuple(o.shape[1:]) for o in outs] == [(16, 32, 48), (24, 16, 24), (40, 8, 12), (80, 4, 6), (112, 4, 6)]


@pytest.mark.parametrize("size", [15, 16, 17])
def test_tf_same_padding_output_size(size):
    conv = TFSamePadConv(1, 1, 5, stride=2, bias=False)
    assert conv(torch.zeros(1, 1, size, size)).shape[-1] == -(-size // 2)


def test_tf_same_padding_puts_the_extra_pixel_bottom_right():
    conv = TFSamePadConv(1, 1, 3, stride=2, bias=False)
    torch.nn.init.ones_(conv.weight)
    with torch.no_grad():
        y = conv(torch.ones(1, 1, 4, 4))
    # total padding 1 on a 4-pixel side: none on top/left, so the first output sums a full 3x3 window
    assert float(y[0, 0, 0, 0]) == 9.0
    assert float(y[0, 0, -1, -1]) == 4.0


@pytest.mark.parametrize("kernel, stride, size", [(1, 1, 13), (3, 1, 13), (5, 1, 12), (3, 2, 13), (5, 2, 12)])
def test_tf_same_padding_equals_an_explicit_zero_pad(kernel, stride, size):
    # symmetric padding goes to the convolution itself, asymmetric through F.pad: both are TF's SAME
    torch.manual_seed(0)
    conv = TFSamePadConv(2, 3, kernel, stride, bias=True)
    x = torch.randn(1, 2, size, size + 3)
    pads = []
    for n in (size + 3, size):
        total = max((-(-n // stride) - 1) * stride + kernel - n, 0)
        pads += [total // 2, total - total // 2]
    with torch.no_grad():
        expected = torch.nn.functional.conv2d(torch.nn.functional.pad(x, pads), conv.weight, conv.bias, stride)
        assert torch.allclose(conv(x), expected, atol=1e-6)


def test_rgbd_sidenet_with_lite0_encoder_trains_and_starts_from_imagenet():
    net = build_network("rgbd-shg-sidenet", "lite-lite0")
    net.init_pretrained()
    assert torch.equal(net.features.encoder.stem[0].weight, imagenet_state_dict()["stem.0.weight"])
    image = torch.rand(2, 3, 64, 96)
    sparse = torch.where(torch.rand(2, 64, 96) < 0.2, torch.rand(2, 64, 96) * 40, torch.zeros(()))
    prior = torch.full((2, 64, 96), 20.0)
    out = net(image, sparse, sparse > 0, prior)
    assert out.disparity.shape == (2, 64, 96)
    assert torch.isfinite(out.disparity).all()
    out.disparity.mean().backward()
    grads = [p.grad for p in net.features.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)


def test_conv_encoder_has_no_pretrained_weights():
    with pytest.raises(ValueError, match="no pretrained weights"):
        build_network("rgbd-shg-sidenet", "lite").init_pretrained()
