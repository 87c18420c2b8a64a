"""The browser tests' harness: the real service under uvicorn on a free loopback port (a subprocess, with
its worker processes), and Debian's Chromium driven by Playwright's Python package.

Every test module here sets ``pytestmark = pytest.mark.browser``. The tests skip, with the reason, when
/usr/bin/chromium or the playwright package is missing (CI installs both: ``apt-get install chromium``;
``pip install playwright``; no ``playwright install``: Debian's browser is used).
Screenshots of each step go to ``test-artifacts/browser/`` (git-ignored).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from demo_helpers import ARTIFACTS, DEMO_KEY, Demo, Server

CHROMIUM = Path(os.environ.get("TW_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--no-first-run", "--disable-quic", "--disable-sync"]
REPO = Path(__file__).resolve().parents[2]
READY_TIMEOUT_S = 180.0
VIEWPORT = {"width": 1360, "height": 900}


def _missing() -> str | None:
    if not CHROMIUM.exists():
        return f"{CHROMIUM} not found (install Debian's chromium: apt-get install -y chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install playwright; no browser download needed)"
    return None


@pytest.fixture(scope="session")
def browser_ready() -> None:
    reason = _missing()
    if reason:
        pytest.skip(reason)


# -- the service ---------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(store: Path, name: str, **settings: str) -> Iterator[Server]:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    port = _free_port()
    log = ARTIFACTS / f"server-{name}.log"
    env = {**os.environ, "TW_MODEL_STORE": str(store), "TW_WARMUP": "false", "TW_WORKERS": "1",
           "TW_LOG_LEVEL": "WARNING", **settings}
    with log.open("wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory",
                                 "--host", "127.0.0.1", "--port", str(port)],
                                cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT)
    server = Server(f"http://127.0.0.1:{port}", proc, log)
    deadline = time.monotonic() + READY_TIMEOUT_S
    try:
        while True:
            if proc.poll() is not None:
                raise AssertionError(f"uvicorn exited with {proc.returncode}:\n{log.read_text()[-3000:]}")
            try:
                with urllib.request.urlopen(server.base + "/readyz", timeout=5) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise AssertionError(f"service not ready after {READY_TIMEOUT_S} s:\n{log.read_text()[-3000:]}")
            time.sleep(0.25)
        yield server
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="session")
def server(browser_ready: None, tiny_store: Path) -> Iterator[Server]:
    """The service over the tiny store: every fusion mode, both stereo sources."""
    yield from _start_server(tiny_store, "tiny")


@pytest.fixture(scope="session")
def empty_server(browser_ready: None, empty_store: Path) -> Iterator[Server]:
    """The service over an empty store: only the classical modes run."""
    yield from _start_server(empty_store, "empty")


@pytest.fixture(scope="session")
def keyed_server(browser_ready: None, empty_store: Path) -> Iterator[Server]:
    """The service over an empty store, started with a client API key (TW_API_KEYS=demo-key-...)."""
    yield from _start_server(empty_store, "keyed", TW_API_KEYS=DEMO_KEY)


# -- the browser -----------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def browser(browser_ready: None) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def demo(browser: Any, server: Server, request: pytest.FixtureRequest) -> Iterator[Demo]:
    yield from _demo(browser, server, request)


@pytest.fixture
def keyed_demo(browser: Any, keyed_server: Server, request: pytest.FixtureRequest) -> Iterator[Demo]:
    yield from _demo(browser, keyed_server, request)


@pytest.fixture
def empty_demo(browser: Any, empty_server: Server, request: pytest.FixtureRequest) -> Iterator[Demo]:
    yield from _demo(browser, empty_server, request)


def _demo(browser: Any, server: Server, request: pytest.FixtureRequest) -> Iterator[Demo]:
    context = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    page = context.new_page()
    name = request.node.name.replace("[", "-").replace("]", "").replace("/", "_")
    d = Demo(page, server, name)
    page.on("pageerror", lambda e: d.errors.append(f"uncaught: {e}"))
    page.on("console", lambda m: d.errors.append(f"console.{m.type}: {m.text}") if m.type == "error" else None)

    # The page must need nothing but this server: any other host is refused and recorded.
    def gate(route: Any) -> None:
        if route.request.url.startswith(server.base) or route.request.url.startswith(("blob:", "data:")):
            route.fallback()
        else:
            d.outside.append(route.request.url)
            route.abort()

    page.route("**/*", gate)
    try:
        yield d
    finally:
        context.close()
    # Console errors are not failures: Chromium logs every 4xx answer, and the error tests ask for those.
    assert not [e for e in d.errors if e.startswith("uncaught")], d.errors
    assert not d.outside, f"the page requested outside hosts: {d.outside}"
