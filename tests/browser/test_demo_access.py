"""The page on a server started with a client API key (TW_API_KEYS): the key field appears when the API
answers 401, with the server's reason; a wrong key is refused and asked for again; the right one is
kept in sessionStorage for the tab, sent as X-API-Key, and the page then works as on an open server."""

from __future__ import annotations

import pytest
from demo_helpers import DEMO_KEY, Demo

pytestmark = pytest.mark.browser


def enter_key(demo: Demo, key: str) -> None:
    demo.page.fill("#api-key", key)
    demo.page.click("#api-key-form button[type=submit]")


def test_the_page_asks_for_the_key_and_keeps_it_for_the_tab(keyed_demo: Demo) -> None:
    demo = keyed_demo
    sent: list[str | None] = []
    demo.page.on("request", lambda r: sent.append(r.headers.get("x-api-key")) if "/v1/" in r.url else None)
    demo.page.goto(demo.server.base + "/")
    demo.page.wait_for_selector("#api-key-form", state="visible")
    assert "needs an API key" in demo.page.locator("#api-key-reason").text_content()
    assert demo.page.evaluate("document.activeElement.id") == "api-key"
    assert demo.page.eval_on_selector_all("#mode option", "os => os.length") == 0  # still waiting for the key
    demo.shot("key-asked")

    enter_key(demo, "not-the-key")
    demo.page.wait_for_function("document.querySelector('#api-key-reason').textContent.includes('not one this "
                                "server knows')")
    assert demo.page.is_visible("#api-key-form")
    assert demo.page.evaluate("sessionStorage.getItem('tw-api-key')") is None, "a refused key is forgotten"

    enter_key(demo, DEMO_KEY)
    demo.page.wait_for_selector("#api-key-form", state="hidden")
    demo.page.wait_for_function("document.querySelector('#mode').options.length > 0")
    assert demo.page.evaluate("sessionStorage.getItem('tw-api-key')") == DEMO_KEY
    assert DEMO_KEY in sent and "not-the-key" in sent
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("street")  # POST /v1/disparity with the key
    assert demo.canvas_rgba("#map")[..., :3].std() > 20
    demo.shot("with-key")

    # A reload in the same tab uses the kept key: no field, the modes load at once.
    demo.page.reload()
    demo.open()
    assert demo.page.is_hidden("#api-key-form")


def test_the_key_field_never_shows_on_an_open_server(empty_demo: Demo) -> None:
    demo = empty_demo.open()
    assert demo.page.is_hidden("#api-key-form")
