"""rig=auto on the demo page: the estimated tele outline is drawn where the server found the tele, the
run details say what was found, and an estimate the server refuses is shown at the rig control."""

from __future__ import annotations

import re

import numpy as np
import pytest
from demo_helpers import Demo
from test_demo_errors import assert_not_stuck, upload

from app.formats import encode_png_rgb
from app.geometry.homography import map_corners_px
from app.geometry.tele_mapping import perturbed_map, render_tele

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def perturbed():
    """Motorcycle with the tele scaled by 3 %, rolled by 0.8 deg and 10 px too high."""
    from skimage.data import stereo_motorcycle

    from app.training.datasets import motorcycle_sample

    s = motorcycle_sample()
    H = perturbed_map(s.rig, 1.03, 0.8, -10.0)
    tele = render_tele(np.ascontiguousarray(stereo_motorcycle()[1]), H, s.rig.tele_hw)
    return encode_png_rgb(s.wide), encode_png_rgb(tele), map_corners_px(H, s.rig.tele_hw)


def test_the_estimated_tele_is_outlined_where_it_was_found(demo: Demo, perturbed) -> None:
    wide, tele, true_corners = perturbed
    demo.open()
    demo.choose(mode="sm", stereo="classical")
    upload(demo, "wide", "moto_wide.png", wide, "image/png")
    upload(demo, "tele", "moto_tele.png", tele, "image/png")
    demo.page.select_option("#rig", "auto")
    demo.page.click("#run")
    demo.wait_done()
    points = demo.page.eval_on_selector("#overlay-wide polygon.tele-estimated", "p => p.getAttribute('points')")
    drawn = np.array([[float(v) for v in pt.split(",")] for pt in points.split()])
    assert drawn.shape == (4, 2) and np.abs(drawn - true_corners).max() < 1.5, (drawn, true_corners)
    # the map's outline is the rectangle the server computed on, not the nominal one
    assert demo.page.locator("#overlay-map polygon.tele-estimated").count() == 1
    info = demo.page.locator("#run-info").text_content()
    roll = re.search(r"auto: [\d,]+ \(zoom [\d.]+, roll (-?[\d.]+)°, \d+ inliers", info)
    assert roll and abs(float(roll.group(1)) - 0.8) <= 0.05, info
    demo.shot("rig-auto", selector="#result-card")


def test_a_refused_estimate_is_shown_at_the_rig_control(demo: Demo, perturbed) -> None:
    wide, _, _ = perturbed
    demo.open()
    demo.choose(mode="sm", stereo="classical")
    upload(demo, "wide", "moto_wide.png", wide, "image/png")
    upload(demo, "tele", "flat.png", encode_png_rgb(np.full((250, 370, 3), 120, np.uint8)), "image/png")
    demo.page.select_option("#rig", "auto")
    demo.page.click("#run")
    text = demo.error_text("rig")
    assert "rig=auto could not locate the tele" in text and "tele_rect" in text and "422" in text, text
    assert_not_stuck(demo)
