"""The working resolution over HTTP: a pair larger than the budget is answered at its own size, the answer
names the grid it was computed on, and a request may ask for another budget within the limits."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest

from app.formats import encode_npy
from app.geometry.working_size import MIN_WORK_PIXELS, format_hw, work_hw_for_budget
from helpers import assert_problem, files

pytestmark = pytest.mark.anyio

BASE = "/v1/disparity?mode=prop&stereo=classical"


def npy(body: bytes) -> np.ndarray:
    return np.load(io.BytesIO(body), allow_pickle=False)


@pytest.mark.parametrize("kind", ["png", "jpeg"])
async def test_a_large_pair_is_answered_at_its_size_from_a_smaller_grid(empty, large_pair, kind):
    r = await empty.post(f"{BASE}&format=npy&work_pixels={MIN_WORK_PIXELS}", files=files(large_pair, kind=kind))
    assert r.status_code == 200, r.text
    work_hw = work_hw_for_budget((256, 640), MIN_WORK_PIXELS)
    assert r.headers["x-work-size"] == format_hw(work_hw) == "404x161"
    d = npy(r.content)
    assert d.shape == (256, 640)
    h, w = d.shape
    assert abs(np.nanmedian(d[h // 3:2 * h // 3, w // 3:2 * w // 3]) - 6.0) < 0.6  # input pixels
    timing = r.headers["server-timing"]
    assert "downscale;dur=" in timing and "upsample;dur=" in timing


async def test_the_json_summary_names_the_working_grid(empty, large_pair, pair):
    r = await empty.post(f"{BASE}&format=json&work_pixels={MIN_WORK_PIXELS}", files=files(large_pair))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["work_size"] == {"width": 404, "height": 161}
    assert (body["width"], body["height"]) == (640, 256)
    # within the service's budget (TW_WORK_PIXELS): its own size, and the same answer as always
    r = await empty.post(f"{BASE}&format=json", files=files(pair))
    assert r.json()["work_size"] == {"width": 256, "height": 96} and r.headers["x-work-size"] == "256x96"


@pytest.mark.parametrize("value", [MIN_WORK_PIXELS - 1, 0, 10 ** 9])
async def test_a_budget_outside_the_limits_is_refused_with_the_limits(empty, pair, value):
    r = await empty.post(f"{BASE}&work_pixels={value}", files=files(pair))
    body = assert_problem(r, 422, "work_pixels", str(MIN_WORK_PIXELS), "TW_MAX_WORK_PIXELS")
    assert str(value) in body["detail"]
    r = await empty.post(f"/v1/bokeh?focus_x=1&focus_y=1&work_pixels={value}", files=files(pair))
    assert_problem(r, 422, "work_pixels")


async def test_bokeh_of_a_large_pair_is_full_size_and_names_its_grid(empty, large_pair):
    url = f"/v1/bokeh?focus_x=320&focus_y=128&mode=prop&stereo=classical&work_pixels={MIN_WORK_PIXELS}"
    r = await empty.post(url, files=files(large_pair))
    assert r.status_code == 200, r.text
    assert r.headers["x-work-size"] == "404x161"
    img = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (256, 640, 3)
    # a refocus from a kept disparity composites on the same grid
    d = np.full((256, 640), 6.0, np.float32)
    r = await empty.post(url, files=files(wide=large_pair.png("wide"), disparity=encode_npy(d)))
    assert r.status_code == 200, r.text
    assert r.headers["x-work-size"] == "404x161" and r.headers["x-disparity-source"] == "upload"
