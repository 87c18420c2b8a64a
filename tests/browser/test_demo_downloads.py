"""Downloads: the files the page writes read back with the server's own decoders and hold the map the
page received (KITTI PNG, npy, PFM, confidence npy, depth npy and PLY, and the bokeh image)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from demo_helpers import Demo, example, example_rgb

from app.formats import (
    decode_kitti_png,
    decode_npy,
    decode_pfm,
    decode_ply,
    depth_to_points,
    encode_kitti_png,
)
from app.geometry import disparity_to_depth_m

pytestmark = pytest.mark.browser


def test_disparity_downloads_decode_to_the_map(demo: Demo) -> None:
    demo.open()
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("motorcycle")
    name, npy = demo.download("#dl-npy")
    assert name == "motorcycle_wide_disparity.npy"
    disparity = decode_npy(npy)
    assert disparity.shape == (500, 741) and np.isfinite(disparity).mean() > 0.9

    name, png = demo.download("#dl-png")
    assert name == "motorcycle_wide_disparity.png"
    kitti = decode_kitti_png(png)
    assert kitti.shape == (500, 741), "the KITTI PNG is not the wide image's size"
    # Bit-exact to the server's own encoder of the same map, and within KITTI's 1/256 px step of it.
    np.testing.assert_array_equal(np.isnan(kitti), ~(np.isfinite(disparity) & (disparity > 0)))
    np.testing.assert_array_equal(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED),
                                  cv2.imdecode(np.frombuffer(encode_kitti_png(disparity), np.uint8),
                                               cv2.IMREAD_UNCHANGED))
    ok = ~np.isnan(kitti)
    assert np.abs(kitti[ok] - disparity[ok]).max() <= 0.5 / 256 + 1e-6

    name, pfm = demo.download("#dl-pfm")
    assert name.endswith(".pfm")
    np.testing.assert_array_equal(decode_pfm(pfm), disparity)

    name, conf = demo.download("#dl-conf")
    confidence = decode_npy(conf)
    assert name.endswith("_confidence.npy") and confidence.shape == (500, 741)
    assert np.nanmin(confidence) >= 0 and np.nanmax(confidence) <= 1
    # No focal length or baseline: no depth downloads.
    assert demo.page.is_disabled("#dl-depth") and demo.page.is_disabled("#dl-ply")

    demo.page.fill("#focus-x", "330")
    demo.page.fill("#focus-y", "300")
    demo.page.click("#render")
    demo.wait_done("Bokeh")
    name, bokeh = demo.download("#dl-bokeh")
    img = cv2.imdecode(np.frombuffer(bokeh, np.uint8), cv2.IMREAD_COLOR)
    assert name == "motorcycle_wide_bokeh.png" and img.shape == (500, 741, 3)
    demo.shot("downloads", selector="#result-card")


def test_depth_downloads_with_focal_length_and_baseline(demo: Demo) -> None:
    ex = example("street")
    f, b = ex["focal_px"], ex["baseline_m"]
    demo.open()
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("street")  # the example sets the focal length and the baseline
    assert float(demo.page.input_value("#focal")) == f and float(demo.page.input_value("#baseline")) == b
    disparity = decode_npy(demo.download("#dl-npy")[1])
    expected = disparity_to_depth_m(disparity, f, b)

    name, data = demo.download("#dl-depth")
    depth = decode_npy(data)
    assert name == "street_wide_depth.npy"
    np.testing.assert_array_equal(np.isnan(depth), np.isnan(expected))
    np.testing.assert_allclose(depth[~np.isnan(depth)], expected[~np.isnan(expected)], rtol=1e-6)

    name, ply = demo.download("#dl-ply")
    assert name == "street_wide_depth.ply"
    points, colours = decode_ply(ply)
    want_points, want_colours = depth_to_points(expected, example_rgb(ex["wide"]), f)
    # One point per pixel of positive disparity (zero is infinitely far: the sky).
    assert points.shape == want_points.shape and len(points) == int((disparity > 0).sum()) > disparity.size // 2
    np.testing.assert_allclose(points, want_points, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(colours, want_colours)

    # Clearing the baseline turns metres off again: the depth downloads are disabled, the bar is in pixels.
    assert " m" in demo.page.get_attribute("#colorbar", "aria-label")
    demo.page.fill("#baseline", "")
    assert demo.page.is_disabled("#dl-ply") and demo.page.is_disabled("#dl-depth")
    assert "depth" not in demo.page.get_attribute("#colorbar", "aria-label")
