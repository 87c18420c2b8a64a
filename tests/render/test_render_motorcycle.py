"""The renderer on a real photo with ground-truth disparity: Middlebury's motorcycle (skimage.data).

Set BOKEH_EXAMPLE_DIR to keep the renders as bokeh_motorcycle_fg.png / bokeh_motorcycle_bg.png there.
"""

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.render import render_bokeh
from app.render.tone import srgb8_to_linear

skimage_data = pytest.importorskip("skimage.data")

MOTORCYCLE_FOCUS = (410, 205)          # the fuel tank, d ~ 53 px
WALL_FOCUS = (560, 60)                 # a cardboard box on the back shelf, d ~ 22 px
TANK = (slice(185, 225), slice(380, 460))
SHELF_BOX = (slice(35, 95), slice(530, 590))


@pytest.fixture(scope="module")
def motorcycle():
    left, _, disparity = skimage_data.stereo_motorcycle()   # inf marks pixels without ground truth
    return left, disparity


def _keep(name: str, image: np.ndarray) -> None:
    folder = os.environ.get("BOKEH_EXAMPLE_DIR")
    if folder:
        cv2.imwrite(str(Path(folder) / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))


@pytest.mark.parametrize("focus, sharp, blurred, name", [
    (MOTORCYCLE_FOCUS, TANK, SHELF_BOX, "bokeh_motorcycle_fg.png"),
    (WALL_FOCUS, SHELF_BOX, TANK, "bokeh_motorcycle_bg.png"),
])
def test_motorcycle_focus_keeps_its_subject_sharp_and_blurs_the_other(motorcycle, sharpness, focus, sharp,
                                                                      blurred, name):
    left, disparity = motorcycle
    out = render_bokeh(left, disparity, focus)
    _keep(name, out)
    assert sharpness(out, *sharp) > 0.8 * sharpness(left, *sharp)
    assert sharpness(out, *blurred) < 0.1 * sharpness(left, *blurred)
    # Blur moves light around, it does not add or remove it: the mean linear light stays, within the
    # percent that occlusion and the hole filling at depth edges redistribute.
    np.testing.assert_allclose(srgb8_to_linear(out).mean((0, 1)), srgb8_to_linear(left).mean((0, 1)),
                               rtol=0.01)
