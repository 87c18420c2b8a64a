"""Errors on the page: each problem+json ``detail`` is shown next to the control that caused it, and
nothing leaves the page stuck (a wrong file type, a mismatched pair, a focus off the image, a bad zoom,
a busy service, a cancelled request)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from demo_helpers import EXAMPLES, Demo

pytestmark = pytest.mark.browser

IDLE_CONTROLS = ("#run", "#mode", "#stereo", "#zoom", "#file-wide", "#example-buttons button >> nth=0")


def assert_not_stuck(demo: Demo) -> None:
    demo.wait_idle()
    for sel in IDLE_CONTROLS:
        assert demo.page.is_enabled(sel), f"{sel} is still disabled"
    assert demo.page.is_disabled("#cancel") and demo.page.is_hidden("#activity")


def upload(demo: Demo, which: str, name: str, data: bytes, mime: str) -> None:
    demo.page.set_input_files(f"#file-{which}", files=[{"name": name, "mimeType": mime, "buffer": data}])
    demo.page.wait_for_function("([w, n]) => document.querySelector(`#meta-${w}`).textContent.startsWith(n)",
                                arg=[which, name])


def test_text_file_as_wide_image_shows_the_detail_and_the_page_recovers(demo: Demo) -> None:
    demo.open()
    upload(demo, "wide", "notes.txt", b"these are my notes, not an image\n", "text/plain")
    upload(demo, "tele", "street_tele.png", (EXAMPLES / "street_tele.png").read_bytes(), "image/png")
    assert "Cannot preview notes.txt" in demo.page.locator("#ph-wide").text_content()
    demo.page.click("#run")
    text = demo.error_text("wide")
    assert "the wide image is not a PNG or JPEG image" in text and "415" in text, text
    assert demo.page.get_attribute("#file-wide", "aria-invalid") == "true"
    assert demo.page.is_hidden("#err-run") and demo.page.is_hidden("#err-tele")
    demo.shot("wrong-file-type")
    assert_not_stuck(demo)
    # The page still works: an example runs and the error is gone.
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("motorcycle")
    assert demo.page.is_hidden("#err-wide")
    assert demo.canvas_rgba("#map")[..., :3].std() > 20
    demo.shot("recovered")


def test_mismatched_pair_shows_the_rig_detail_at_the_tele_image(demo: Demo) -> None:
    demo.open()
    upload(demo, "wide", "street_wide.png", (EXAMPLES / "street_wide.png").read_bytes(), "image/png")
    upload(demo, "tele", "motorcycle_tele.png", (EXAMPLES / "motorcycle_tele.png").read_bytes(), "image/png")
    demo.page.click("#run")
    text = demo.error_text("tele")
    assert "does not match the tele rectangle" in text and "check the zoom or tele_rect" in text, text
    demo.shot("mismatched-pair")
    assert_not_stuck(demo)


@pytest.mark.parametrize("zoom, rect, slot, needle", [
    ("0.5", "", "zoom", "zoom must be a finite number above 1"),
    ("2", "10,10,5000,20", "tele_rect", "must lie inside"),
    ("2", "1,2,3", "tele_rect", "tele_rect must be four integers"),
])
def test_rig_parameters_errors_are_shown_at_their_field(demo: Demo, zoom: str, rect: str, slot: str,
                                                        needle: str) -> None:
    demo.open()
    upload(demo, "wide", "motorcycle_wide.png", (EXAMPLES / "motorcycle_wide.png").read_bytes(), "image/png")
    upload(demo, "tele", "motorcycle_tele.png", (EXAMPLES / "motorcycle_tele.png").read_bytes(), "image/png")
    demo.page.fill("#zoom", zoom)
    demo.page.fill("#tele-rect", rect)
    demo.page.click("#run")
    assert needle in demo.error_text(slot)
    assert demo.page.is_hidden("#err-run")
    assert_not_stuck(demo)


def test_focus_off_the_image_shows_the_detail_at_the_focus_fields(demo: Demo) -> None:
    demo.open()
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("motorcycle")
    demo.page.fill("#focus-x", "5000")
    demo.page.fill("#focus-y", "10")
    demo.page.click("#render")
    text = demo.error_text("focus")
    assert "off the image" in text and "x must be in [0, 740]" in text, text
    demo.shot("focus-off-image")
    assert_not_stuck(demo)
    assert demo.page.is_enabled("#render")
    # A focus on the image then renders.
    demo.page.fill("#focus-x", "300")
    demo.page.click("#render")
    demo.wait_done("Bokeh")
    assert demo.page.is_hidden("#err-focus") and demo.page.is_visible("#img-after")


def test_busy_service_says_so_and_retries_once_after_retry_after(demo: Demo) -> None:
    demo.open()
    demo.choose(mode="prop", stereo="classical")
    refused: list[str] = []

    def busy_once(route) -> None:  # the first disparity request is refused as an overloaded server does
        if not refused:
            refused.append(route.request.url)
            route.fulfill(status=503, headers={"Retry-After": "2", "Content-Type": "application/problem+json"},
                          body=json.dumps({"type": "https://tele-wide.dev/problems/overloaded",
                                           "title": "Service overloaded", "status": 503,
                                           "detail": "the queue is full (8 waiting); retry after 2 s"}))
        else:
            route.fallback()

    demo.page.route("**/v1/disparity?*", busy_once)
    demo.page.click("#example-buttons button[data-example=motorcycle]")
    demo.page.wait_for_function("document.querySelector('#status').textContent.includes('busy, retrying in')")
    assert "Service busy, retrying in" in demo.page.locator("#activity-text").text_content()
    demo.shot("busy-retrying", full_page=False)
    demo.wait_done()
    assert len(refused) == 1 and demo.page.is_hidden("#err-run")
    assert demo.canvas_rgba("#map")[..., :3].std() > 20


def test_busy_twice_shows_the_detail(demo: Demo) -> None:
    demo.open()

    def always_busy(route) -> None:
        route.fulfill(status=503, headers={"Retry-After": "1", "Content-Type": "application/problem+json"},
                      body=json.dumps({"type": "https://tele-wide.dev/problems/overloaded",
                                       "title": "Service overloaded", "status": 503,
                                       "detail": "the queue is full (8 waiting); retry after 1 s"}))

    demo.page.route("**/v1/disparity?*", always_busy)
    demo.page.click("#example-buttons button[data-example=street]")
    assert "the queue is full" in demo.error_text("run")
    assert_not_stuck(demo)


def test_cancel_aborts_the_request(demo: Demo) -> None:
    demo.open()
    held: list = []
    failed: list[str] = []
    demo.page.route("**/v1/disparity?*", lambda route: held.append(route))  # never answered
    demo.page.on("requestfailed", lambda r: failed.append(r.failure) if "/v1/disparity" in r.url else None)
    demo.page.click("#example-buttons button[data-example=motorcycle]")
    demo.page.wait_for_function("document.body.classList.contains('is-busy')")
    demo.page.wait_for_function("document.querySelector('#status').textContent.startsWith('Computing')")
    assert demo.page.is_disabled("#run") and demo.page.is_disabled("#render") and demo.page.is_enabled("#cancel")
    assert demo.page.is_disabled("#example-buttons button >> nth=0")
    demo.shot("in-flight", full_page=False)
    demo.page.click("#cancel")
    demo.page.wait_for_function("document.querySelector('#status').textContent === 'Cancelled.'")
    assert_not_stuck(demo)
    # The one request (disparity and confidence come in one npz) was aborted by the page, not answered.
    demo.page.wait_for_timeout(200)
    assert len(held) == 1 and "format=npz" in held[0].request.url
    assert len(failed) == 1 and "ABORTED" in failed[0], failed
    assert demo.page.is_hidden("#err-run")
    # The page works after a cancel.
    demo.page.unroute("**/v1/disparity?*")
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("motorcycle")
    assert np.asarray(demo.canvas_rgba("#map")).shape[:2] == (500, 741)
