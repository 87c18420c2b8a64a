"""Bokeh from the page: click to focus, the render changes with the focus and keeps the focused area
sharp, the sliders re-render on release, and the before/after slider moves the split."""

from __future__ import annotations

import re
import shutil
from urllib.parse import parse_qs, urlparse

import cv2
import numpy as np
import pytest
from demo_helpers import ARTIFACTS, Demo, example_rgb

from app.formats import decode_npy

pytestmark = pytest.mark.browser

SIZE = (741, 500)          # the motorcycle wide image, (W, H)
FOREGROUND = (330, 300)    # on the motorcycle's engine, inside the tele FOV
PATCH = 12                 # half-size of the window compared around a point


def patch(img: np.ndarray, xy: tuple[int, int], r: int = PATCH) -> np.ndarray:
    x, y = xy
    return img[y - r:y + r + 1, x - r:x + r + 1].astype(np.float32)


def mad(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).mean())


def sharpness(img: np.ndarray) -> float:
    grey = cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_RGB2GRAY)
    return float(cv2.Laplacian(grey, cv2.CV_32F).var())


def disparity_at(readout: str) -> float:
    m = re.search(r"disparity ([\d.]+) px", readout)
    assert m, readout
    return float(m.group(1))


def focus_set(demo: Demo, target: tuple[int, int]) -> tuple[int, int]:
    """The focus the page took from a click aimed at ``target``: within a pixel of it (the browser reports
    whole CSS pixels, and the image is shown at about one CSS pixel per image pixel)."""
    got = (int(demo.page.input_value("#focus-x")), int(demo.page.input_value("#focus-y")))
    assert abs(got[0] - target[0]) <= 1 and abs(got[1] - target[1]) <= 1, (got, target)
    return got


def near_and_far(disparity: np.ndarray, wide: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]]:
    """The nearest and the farthest textured points of the computed map whose patch lies at one depth
    (disparity spread under 1 px), so that focusing there must leave the whole patch sharp. Chosen from
    the map the page received, so the test checks the page and the renderer, not the estimator."""
    grey = cv2.cvtColor(wide, cv2.COLOR_RGB2GRAY)
    lap = cv2.Laplacian(grey, cv2.CV_32F)
    h, w = disparity.shape
    found = []
    for y in range(PATCH + 4, h - PATCH - 4, 8):
        for x in range(PATCH + 4, w - PATCH - 4, 8):
            d = patch(disparity, (x, y))
            if not np.isfinite(d).all() or d.max() - d.min() > 1.0 or patch(lap, (x, y)).var() < 150:
                continue
            found.append((float(d.mean()), (x, y)))
    assert len(found) > 20, "too few textured, single-depth patches in the map"
    found.sort()
    return found[-1][1], found[0][1]


def run_motorcycle(demo: Demo) -> None:
    demo.open()
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("motorcycle")


def test_focus_foreground_then_background(demo: Demo) -> None:
    run_motorcycle(demo)
    wide = example_rgb("motorcycle_wide.png")
    disparity = decode_npy(demo.download("#dl-npy")[1])
    near_pt, far_pt = near_and_far(disparity, wide)
    # The read-out under the cursor agrees: the two points lie at clearly different depths.
    d_fg = disparity_at(demo.hover_image("#map", *near_pt, SIZE))
    d_bg = disparity_at(demo.hover_image("#map", *far_pt, SIZE))
    assert d_fg - d_bg > 10, (near_pt, d_fg, far_pt, d_bg)

    demo.click_image("#img-wide", *near_pt, SIZE)
    demo.wait_done("Bokeh")
    fg = focus_set(demo, near_pt)
    near = demo.image_rgb("#img-after")
    demo.shot("focus-foreground")
    assert near.shape == wide.shape
    assert mad(patch(near, fg), patch(wide, fg)) < 4, "the focused area is not sharp"
    assert mad(patch(near, far_pt), patch(wide, far_pt)) > 8, "the background is not blurred"
    assert sharpness(patch(near, far_pt)) < 0.5 * sharpness(patch(wide, far_pt))

    demo.click_image("#img-wide", *far_pt, SIZE)
    demo.wait_done("Bokeh")
    bg = focus_set(demo, far_pt)
    far = demo.image_rgb("#img-after")
    demo.shot("focus-background")
    assert mad(far, near) > 2, "the render did not change with the focus"
    assert mad(patch(far, bg), patch(wide, bg)) < 4, "the focused background is not sharp"
    assert mad(patch(far, near_pt), patch(wide, near_pt)) > 8, "the foreground is not blurred"
    assert sharpness(patch(far, near_pt)) < 0.5 * sharpness(patch(wide, near_pt))
    assert "from the cached disparity" in demo.page.locator("#bokeh-info").text_content()

    # The README's screenshot: the motorcycle, its disparity and this bokeh.
    demo.click_image("#map", *near_pt, SIZE)
    demo.wait_done("Bokeh")
    demo.page.mouse.move(0, 0)
    path = demo.shot("readme")
    shutil.copyfile(path, ARTIFACTS / "demo.png")


def test_bokeh_reuses_the_cached_disparity(demo: Demo) -> None:
    """The bokeh request sends the disparity the page holds, never the tele image."""
    run_motorcycle(demo)
    sent: list[dict] = []
    demo.page.on("request", lambda r: sent.append({"url": r.url, "body": r.post_data_buffer or b""})
                 if "/v1/" in r.url else None)
    demo.click_image("#img-wide", *FOREGROUND, SIZE)
    demo.wait_done("Bokeh")
    fx, fy = focus_set(demo, FOREGROUND)
    assert len(sent) == 1 and "/v1/bokeh?" in sent[0]["url"], [s["url"] for s in sent]
    body = sent[0]["body"]
    assert b'name="disparity"; filename="disparity.npy"' in body and b"\x93NUMPY" in body
    assert b'name="tele"' not in body
    assert f"focus_x={fx}&focus_y={fy}" in sent[0]["url"]


def test_sliders_re_render_on_release_and_split(demo: Demo) -> None:
    run_motorcycle(demo)
    demo.click_image("#img-wide", *FOREGROUND, SIZE)
    demo.wait_done("Bokeh")
    before = demo.image_rgb("#img-after")
    requests: list[str] = []
    demo.page.on("request", lambda r: requests.append(r.url) if "/v1/bokeh" in r.url else None)
    # A drag on the strength slider: mouse down, move, release; one render, on release.
    slider = demo.page.locator("#strength")
    slider.scroll_into_view_if_needed()
    box = slider.bounding_box()
    y = box["y"] + box["height"] / 2
    demo.page.mouse.move(box["x"] + box["width"] * 0.17, y)
    demo.page.mouse.down()
    for f in (0.3, 0.45, 0.6, 0.75):
        demo.page.mouse.move(box["x"] + box["width"] * f, y)
    assert requests == [], "the slider rendered before it was released"
    with demo.page.expect_response(lambda r: "/v1/bokeh" in r.url):
        demo.page.mouse.up()
    demo.wait_idle()
    assert len(requests) == 1
    strength = float(demo.page.input_value("#strength"))
    assert strength > 1.5 and float(parse_qs(urlparse(requests[0]).query)["strength"][0]) == strength
    stronger = demo.image_rgb("#img-after")
    wide = example_rgb("motorcycle_wide.png")
    # Areas far from the focus depth were already at the maximum radius; the others blur more.
    assert mad(stronger, wide) > mad(before, wide) + 0.5
    assert demo.page.locator("#strength-out").text_content() == f"{strength:.2f}"
    # The maximum radius by keyboard: each arrow press is a release.
    demo.page.focus("#max-radius")
    with demo.page.expect_response(lambda r: "/v1/bokeh" in r.url):
        demo.page.keyboard.press("Home")
    demo.wait_idle()
    flat = demo.image_rgb("#img-after")
    assert "max_radius=0" in requests[-1]
    assert mad(flat, wide) < 1.0, "a zero radius must leave the image unblurred"
    # Before/after: the render is clipped from the left at the split.
    demo.page.fill("#split", "20")
    clip = demo.page.eval_on_selector("#img-after", "i => i.style.clipPath")
    assert clip == "inset(0px 0px 0px 20%)"
    demo.shot("split-20", selector="#bokeh-card")
