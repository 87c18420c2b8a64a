"""The robust plane fit: outliers and nearer objects do not pull the plane."""

import numpy as np

from app.fusion.completion import fit_plane_robust


def test_robust_plane_ignores_outliers_and_the_object_in_front():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 100, 400), rng.uniform(0, 50, 400)
    d = 2.0 + 0.05 * x + 0.1 * y
    d[:150] += 15.0     # 37 % of the points on a nearer object
    d[150:170] = 0.0    # 5 % gross mismatches behind
    p = fit_plane_robust(x, y, d, inlier_px=1.0, iters=64, behind_penalty=1.0)
    np.testing.assert_allclose(p, [0.05, 0.1, 2.0], atol=1e-6)


def test_line_fit_without_horizontal_slope():
    rng = np.random.default_rng(0)
    y = rng.uniform(0, 100, 300)
    x = rng.uniform(0, 500, 300)
    d = 0.3 * y + 2.0
    d[:60] += 25.0  # 20 % outliers: a car on the road
    a, b, c = fit_plane_robust(x, y, d, inlier_px=1.0, iters=64, slope_x=False)
    assert (a, round(b, 4), round(c, 3)) == (0.0, 0.3, 2.0)
