import numpy as np
import pytest

from app.render.tone import (HIGHLIGHT_THRESHOLD, compress_highlights, expand_highlights, linear_to_srgb8,
                             srgb8_to_linear)


def test_every_srgb_code_survives_decode_encode():
    codes = np.arange(256, dtype=np.uint8)
    np.testing.assert_array_equal(linear_to_srgb8(srgb8_to_linear(codes)), codes)


def test_decode_is_linear_light():
    lin = srgb8_to_linear(np.array([0, 128, 255], np.uint8))
    np.testing.assert_allclose(lin, [0.0, 0.2158605, 1.0], atol=1e-6)   # sRGB 128/255 is 21.6 % light


def test_highlight_boost_raises_only_highlights_and_compress_inverts_it():
    rng = np.random.default_rng(1)
    lin = rng.random((500, 3)).astype(np.float32)
    boosted = expand_highlights(lin, 3.0)
    peak = lin.max(axis=1)
    np.testing.assert_array_equal(boosted[peak <= HIGHLIGHT_THRESHOLD], lin[peak <= HIGHLIGHT_THRESHOLD])
    assert (boosted[peak > 0.8].max(axis=1) > peak[peak > 0.8]).all()
    assert expand_highlights(np.ones((1, 3), np.float32), 3.0) == pytest.approx(4.0)
    np.testing.assert_allclose(compress_highlights(boosted, 3.0), lin, atol=1e-5)


def test_zero_boost_is_identity():
    lin = np.random.default_rng(2).random((10, 3)).astype(np.float32)
    assert expand_highlights(lin, 0.0) is lin
    assert compress_highlights(lin, 0.0) is lin
