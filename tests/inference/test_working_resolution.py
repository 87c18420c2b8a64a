"""Pairs larger than the working budget: run on the working grid, answered at the input size; pairs within
it run exactly as they always did."""

import numpy as np
import pytest

from app.errors import RigError
from app.fusion.classical_stereo import SgbmConfig
from app.geometry import TeleWideRig
from app.geometry.working_size import work_hw_for_budget
from app.inference.modes import StereoSource
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.inference.working_resolution import to_work_grid


@pytest.fixture(scope="module")
def registry(tiny_store):
    return ModelRegistry.load(tiny_store)


def request(pair, mode, work_hw=None, stereo="classical"):
    rig = TeleWideRig.centred(pair.wide.shape[:2], tele_hw=pair.tele.shape[:2])
    return PipelineRequest(pair.wide, pair.tele, rig, mode, StereoSource(stereo), work_hw)


def centre(d: np.ndarray) -> np.ndarray:
    h, w = d.shape
    return d[h // 4 + h // 16:3 * h // 4 - h // 16, w // 4 + w // 16:3 * w // 4 - w // 16]


@pytest.mark.parametrize("mode,stereo", [("prop", "classical"), ("full", "classical"), ("ds_fgs", "learned")])
def test_a_pair_within_the_budget_runs_bit_identically(registry, pair, mode, stereo):
    pipeline = Pipeline(registry)
    before = pipeline.run(request(pair, mode, None, stereo))
    own = work_hw_for_budget(pair.wide.shape[:2], 500_000)
    after = pipeline.run(request(pair, mode, own, stereo))
    assert np.array_equal(before.disparity, after.disparity, equal_nan=True)
    assert np.array_equal(before.confidence, after.confidence)
    assert after.work_hw == pair.wide.shape[:2] and "upsample" not in after.timings_ms


def test_a_larger_pair_is_answered_at_its_size_in_its_pixels(registry, make_pair):
    big = make_pair((192, 512), disparity_px=6)
    res = Pipeline(registry).run(request(big, "prop", (96, 256)))
    assert res.work_hw == (96, 256)
    assert res.disparity.shape == res.confidence.shape == (192, 512)
    assert np.isfinite(res.disparity).all() and 0 <= res.confidence.min() <= res.confidence.max() <= 1
    # the plane's disparity in input pixels, not in the working grid's (3)
    assert abs(np.median(centre(res.disparity)) - 6.0) < 0.5
    assert {"downscale", "sgbm", "completion", "upsample"} <= set(res.timings_ms)


def test_the_search_range_follows_the_working_grid(registry, make_pair):
    """A close-up beyond the tuned range of the reference picture is missed at the input size and found on a
    working grid twice the reference picture's linear size, whose range is twice as long."""
    big = make_pair((160, 448), disparity_px=40)
    work_hw = (80, 224)
    sgbm = SgbmConfig(max_disparity_wide_px=16, reference_pixels=80 * 224 // 4)
    assert sgbm.on_work_grid(work_hw).max_disparity_wide_px == pytest.approx(32)
    pipeline = Pipeline(registry, classical=sgbm)
    native = centre(pipeline.run(request(big, "sm")).disparity)
    reduced = centre(pipeline.run(request(big, "sm", work_hw)).disparity)
    assert not np.nanmedian(native) == pytest.approx(40, abs=2)  # 40 px lie beyond its 16
    assert np.isfinite(reduced).mean() > 0.8 and np.nanmedian(reduced) == pytest.approx(40, abs=1)


def test_the_range_is_the_same_fraction_of_the_width_at_12_mp_as_at_0_3_mp():
    sgbm = SgbmConfig()
    small_w = 632  # 632 x 474: 0.3 MP, matched at its own size with the tuned range
    work = work_hw_for_budget((3000, 4000), 500_000)
    assert sgbm.on_work_grid(work).max_disparity_wide_px / work[1] == pytest.approx(
        sgbm.max_disparity_wide_px / small_w, rel=0.01)


def test_the_tele_may_come_decoded_at_a_reduced_size(make_pair):
    big = make_pair((192, 512), disparity_px=6)
    rig = TeleWideRig.centred(big.wide.shape[:2], tele_hw=big.tele.shape[:2])
    half = np.ascontiguousarray(big.tele[::2, ::2])
    pair = to_work_grid(big.wide, half, rig, (96, 256))
    assert pair.tele.shape[:2] == pair.rig.tele_hw == (48, 128)
    with pytest.raises(RigError, match="tele"):
        to_work_grid(big.wide, np.ascontiguousarray(big.tele[:, :100]), rig, (96, 256))
