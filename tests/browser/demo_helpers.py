"""What the browser tests share besides fixtures: the running server, a page with the steps a user
takes, and the bundled examples."""

from __future__ import annotations

import base64
import json
import subprocess
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "test-artifacts" / "browser"
EXAMPLES = REPO / "app" / "static" / "examples"
RUN_TIMEOUT_MS = 120_000
DEMO_KEY = "demo-key-4b8e2f6a1c9d"  # the client API key of the keyed_server fixture


@dataclass
class Server:
    base: str
    proc: subprocess.Popen
    log: Path

    def get_json(self, path: str) -> Any:
        with urllib.request.urlopen(self.base + path, timeout=30) as r:
            return json.loads(r.read())


class Demo:
    """One page of the demo, with the steps a user takes and reads of what the page shows."""

    def __init__(self, page: Any, server: Server, name: str) -> None:
        self.page = page
        self.server = server
        self.name = name
        self.errors: list[str] = []
        self.outside: list[str] = []
        self.shots: list[Path] = []

    # steps
    def open(self) -> Demo:
        self.page.goto(self.server.base + "/")
        self.page.wait_for_function("document.querySelector('#mode').options.length > 0 && "
                                    "document.querySelectorAll('#example-buttons button').length === 2")
        return self

    def choose(self, mode: str | None = None, stereo: str | None = None) -> None:
        if mode is not None:
            self.page.select_option("#mode", mode)
        if stereo is not None:
            self.page.select_option("#stereo", stereo)

    def run_example(self, key: str) -> None:
        self.page.click(f"#example-buttons button[data-example={key}]")
        self.wait_done()

    def wait_done(self, prefix: str = "Done") -> None:
        self.page.wait_for_function(
            "([p]) => !document.body.classList.contains('is-busy') && "
            "document.querySelector('#status').textContent.startsWith(p)", arg=[prefix], timeout=RUN_TIMEOUT_MS)

    def wait_idle(self) -> None:
        self.page.wait_for_function("!document.body.classList.contains('is-busy')", timeout=RUN_TIMEOUT_MS)

    def _page_point(self, selector: str, x: float, y: float, size: tuple[int, int]) -> tuple[float, float]:
        """Page coordinates of the centre of wide pixel (x, y) on an element showing the whole (W, H) image."""
        el = self.page.locator(selector)
        el.scroll_into_view_if_needed()
        box = el.bounding_box()
        return box["x"] + (x + 0.5) / size[0] * box["width"], box["y"] + (y + 0.5) / size[1] * box["height"]

    def click_image(self, selector: str, x: float, y: float, size: tuple[int, int]) -> None:
        self.page.mouse.click(*self._page_point(selector, x, y, size))

    def hover_image(self, selector: str, x: float, y: float, size: tuple[int, int]) -> str:
        self.page.mouse.move(*self._page_point(selector, x, y, size))
        return self.page.locator("#readout").text_content()

    def shot(self, step: str, full_page: bool = True, selector: str | None = None) -> Path:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        path = ARTIFACTS / f"{self.name}--{step}.png"
        if selector:
            self.page.locator(selector).screenshot(path=str(path))
        else:
            self.page.screenshot(path=str(path), full_page=full_page)
        self.shots.append(path)
        return path

    # reads
    def canvas_rgba(self, selector: str = "#map") -> np.ndarray:
        """(H, W, 4) uint8 pixels of a canvas, as the page drew them."""
        data = self.page.evaluate("""(sel) => {
            const c = document.querySelector(sel);
            const px = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let s = ''; for (let i = 0; i < px.length; i += 0x8000) s += String.fromCharCode(...px.subarray(i, i + 0x8000));
            return {w: c.width, h: c.height, b64: btoa(s)};
        }""", selector)
        return np.frombuffer(base64.b64decode(data["b64"]), np.uint8).reshape(data["h"], data["w"], 4)

    def image_rgb(self, selector: str) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the file an <img> shows (its blob: URL fetched in the page)."""
        b64 = self.page.evaluate("""async (sel) => {
            const blob = await (await fetch(document.querySelector(sel).src)).blob();
            const buf = new Uint8Array(await blob.arrayBuffer());
            let s = ''; for (let i = 0; i < buf.length; i += 0x8000) s += String.fromCharCode(...buf.subarray(i, i + 0x8000));
            return btoa(s);
        }""", selector)
        bgr = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
        assert bgr is not None, f"{selector} does not show a decodable image"
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def download(self, selector: str) -> tuple[str, bytes]:
        with self.page.expect_download() as info:
            self.page.click(selector)
        d = info.value
        return d.suggested_filename, Path(d.path()).read_bytes()

    def error_text(self, slot: str, timeout_ms: float = 30_000) -> str:
        el = self.page.locator(f"#err-{slot}")
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        try:
            el.wait_for(state="visible", timeout=timeout_ms)
        except PlaywrightTimeout:
            shown = self.page.eval_on_selector_all(".field-error:not([hidden])", "es => es.map(e => [e.id, e.textContent])")
            raise AssertionError(f"no error at #err-{slot}; shown: {shown}") from None
        return el.text_content()


def example(key: str) -> dict:
    entries = json.loads((EXAMPLES / "examples.json").read_text())["examples"]
    return next(e for e in entries if e["key"] == key)


def example_rgb(filename: str) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(EXAMPLES / filename), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)

