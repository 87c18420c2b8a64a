import math

import numpy as np
import pytest

from app.render.lens import coc_radius_px, disc_half_width, disc_kernel, strength_from_aperture


def test_coc_is_linear_in_disparity_difference_signed_and_clipped():
    d = np.array([[10.0, 20.0, 30.0, 60.0, -40.0]], np.float32)
    r = coc_radius_px(d, focus_disparity_px=20.0, strength=0.5, max_radius_px=16.0)
    np.testing.assert_allclose(r, [[-5.0, 0.0, 5.0, 16.0, -16.0]])
    assert r.dtype == np.float32 and r.shape == d.shape


def test_strength_matches_the_exact_thin_lens_blur_circle():
    # A 50 mm f/2 lens (A = 25 mm) focused at 2 m, a 10 mm baseline, 1000 px focal length.
    f_m, aperture_m, z_focus_m, baseline_m, focal_px, pixel_m = 0.05, 0.025, 2.0, 0.01, 1000.0, 0.05 / 1000
    strength = strength_from_aperture(aperture_m, baseline_m)
    assert strength == pytest.approx(1.25)
    for z in (0.8, 1.5, 3.0, 10.0):
        exact_diameter_m = aperture_m * f_m * abs(z - z_focus_m) / (z * (z_focus_m - f_m))
        d, d_focus = focal_px * baseline_m / z, focal_px * baseline_m / z_focus_m
        radius_px = abs(float(coc_radius_px(np.float32([d]), d_focus, strength, 1e9)[0]))
        # The approximation z_focus >> f costs f / (z_focus - f) = 2.6 % here.
        assert radius_px == pytest.approx(exact_diameter_m / 2 / pixel_m, rel=0.03)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_strength_from_aperture_refuses_non_positive(bad):
    with pytest.raises(ValueError):
        strength_from_aperture(bad, 0.01)


@pytest.mark.parametrize("radius", [0.0, 0.3, 1.0, 2.5, 7.0, 16.0])
def test_disc_kernel_is_a_normalised_symmetric_disc(radius):
    k = disc_kernel(radius)
    half = disc_half_width(radius)
    assert k.shape == (2 * half + 1, 2 * half + 1)
    assert k.sum() == pytest.approx(1.0, abs=1e-5)
    np.testing.assert_allclose(k, k.T, atol=1e-7)
    np.testing.assert_allclose(k, k[::-1, ::-1], atol=1e-7)
    if radius >= 2:
        # Its support is the disc: area pi r^2 within a pixel ring, and round: the square's corner
        # pixel is covered less than the middle of its edge.
        area = (k > 0).sum()
        assert math.pi * (radius - 1) ** 2 < area < math.pi * (radius + 1) ** 2
        assert k[0, 0] < k[0, half]
    assert not k.flags.writeable          # cached: callers must not be able to change it


def test_disc_kernel_below_half_a_pixel_is_identity():
    np.testing.assert_array_equal(disc_kernel(0.4), np.ones((1, 1), np.float32))
