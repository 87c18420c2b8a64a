"""The working grid: sizes, and resampling that keeps disparities meaningful."""

import numpy as np
import pytest

from app.geometry.work_grid import resize_image, to_work_map, to_work_samples, work_hw, work_scale


def test_work_size_keeps_the_aspect_and_zero_means_no_resizing():
    assert work_hw((375, 1242), 384) == (116, 384)
    assert work_hw((540, 960), 384) == (216, 384)
    assert work_hw((375, 1242), 0) == (375, 1242)
    assert work_scale((375, 1242), 384) == pytest.approx(384 / 1242)


def test_point_samples_are_measured_values_in_working_pixels():
    rng = np.random.default_rng(0)
    d = rng.uniform(5, 50, (90, 300)).astype(np.float32)
    d[rng.random(d.shape) < 0.3] = np.nan
    out = to_work_samples(d, (30, 100), 0.25)  # a power of two: the scaled values are exact
    assert out.shape == (30, 100)
    measured = set((d[np.isfinite(d)] * np.float32(0.25)).tolist())
    assert all(float(v) in measured for v in out[np.isfinite(out)])
    assert np.isnan(out).mean() == pytest.approx(0.3, abs=0.08)


def test_dense_maps_average_without_smearing_holes_and_images_shrink_by_area():
    d = np.full((40, 120), 30.0, np.float32)
    d[:, :60] = np.nan
    out = to_work_map(d, (20, 60), 0.5)
    assert np.isnan(out[:, :29]).all() and np.allclose(out[:, 31:], 15.0)
    img = np.zeros((40, 120, 3), np.uint8)
    img[::2] = 255  # stripes finer than the output grid average to grey instead of aliasing
    assert np.abs(resize_image(img, (20, 60)).astype(int) - 128).max() <= 1
