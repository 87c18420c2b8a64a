"""The demo page: served offline at /, its choices filled from the API, an example pair run end to end,
every fusion mode run from the page, and the keyboard and screen-reader basics."""

from __future__ import annotations

import re
import urllib.request

import numpy as np
import pytest
from demo_helpers import Demo, Server, example

from app.formats import colorize, decode_npy
from app.geometry import TeleWideRig

pytestmark = pytest.mark.browser


def test_page_and_assets_are_served_with_nothing_from_outside(server: Server) -> None:
    with urllib.request.urlopen(server.base + "/") as r:
        assert r.status == 200 and r.headers["content-type"].startswith("text/html")
        html = r.read().decode()
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", html), "the page must not load from another host"
    modules = ("api", "formats", "colormap", "colorbar", "rig", "apikey", "page", "errors", "controls", "overlays",
               "images", "service", "result", "bokeh", "run", "downloads", "examples")
    for asset in ("/static/app.js", "/static/style.css", *(f"/static/js/{m}.js" for m in modules),
                  "/static/examples/examples.json"):
        with urllib.request.urlopen(server.base + asset) as r:
            assert r.status == 200, asset
            body = r.read().decode()
            assert "https://" not in body and "http://" not in body.replace("http://www.w3.org/2000/svg", ""), asset
        if asset.endswith(".js"):
            assert r.headers["content-type"].startswith("text/javascript"), "ES modules need a JavaScript type"


def test_modes_and_stereo_sources_come_from_the_api(demo: Demo) -> None:
    demo.open()
    modes = demo.server.get_json("/v1/fusion-modes")
    options = demo.page.eval_on_selector_all("#mode option", "os => os.map(o => [o.value, o.disabled])")
    assert [o[0] for o in options] == [m["name"] for m in modes["modes"]]
    assert all(not disabled for _, disabled in options), "the tiny store runs every mode"
    assert demo.page.input_value("#mode") == modes["default"]
    stereo = demo.page.eval_on_selector_all("#stereo option", "os => os.map(o => o.value)")
    assert stereo == ["", "learned", "classical"]
    demo.shot("loaded")


def test_unavailable_modes_are_disabled_with_their_reason(empty_demo: Demo) -> None:
    demo = empty_demo.open()
    modes = {m["name"]: m for m in demo.server.get_json("/v1/fusion-modes")["modes"]}
    options = dict(demo.page.eval_on_selector_all("#mode option", "os => os.map(o => [o.value, o.disabled])"))
    assert options == {name: not m["available"] for name, m in modes.items()}
    assert not options["prop"] and options["full"], "an empty store runs prop (classical) but not full"
    demo.page.click("details.unavailable summary")
    rows = demo.page.eval_on_selector_all("table.reasons tbody tr",
                                          "rs => rs.map(r => [...r.cells].map(c => c.textContent))")
    assert [r[0] for r in rows] == [n for n, m in modes.items() if not m["available"]]
    for name, learned, classical in rows:
        # Each cell is the server's reason for that stereo source, less the list of working modes
        # (shown once below the table).
        for cell, s in ((learned, "learned"), (classical, "classical")):
            reason = modes[name]["stereo"][s]["reason"]
            assert cell and cell in reason and "not in the model store" in cell, (name, s, cell)
            assert f"stereo={s}: {reason}" in modes[name]["reason"]
    working = modes["full"]["stereo"]["learned"]["reason"].split("modes that work with the loaded models: ")[1]
    note = demo.page.locator("details.unavailable p").text_content()
    assert note == f"Modes that work with the loaded models: {working}"
    # The learned stereo source cannot run prop here: disabled, and the reason is on the page.
    assert demo.page.eval_on_selector("#stereo option[value=learned]", "o => o.disabled")
    assert "mt-tw-smnet" in demo.page.locator("#stereo-desc").text_content()
    demo.shot("unavailable-modes")


def test_example_pair_shows_a_disparity_map_with_its_colour_bar(demo: Demo) -> None:
    ex = example("street")
    demo.open()
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("street")
    demo.shot("street-done")
    w, h = ex["wide_size"]
    rgba = demo.canvas_rgba("#map")
    assert rgba.shape == (h, w, 4)
    rgb = rgba[..., :3].astype(np.float32)
    assert rgb.std() > 20, "the disparity colours are (nearly) constant"
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 50, "too few distinct colours for a disparity map"
    # Colourised here exactly as the server's format=color does it (inferno over the 1st-99th
    # percentiles), from the float32 map the page received.
    disparity = decode_npy(demo.download("#dl-npy")[1])
    valid = disparity[np.isfinite(disparity)]
    lo, hi = np.percentile(valid.astype(np.float64), [1, 99])
    same = np.all(rgba[..., :3] == colorize(disparity, lo, hi), axis=-1)
    assert same.mean() > 0.995, f"only {same.mean():.4f} of the pixels have the server's colour"
    # The colour bar runs through the same colormap, dark (low disparity) to bright (high).
    bar = demo.canvas_rgba("#colorbar")
    strip = bar[16 + 7, 28:-28, :3].astype(int)  # the middle row of the strip (see colorbar.js)
    inferno = colorize(np.linspace(0, 1, 256, dtype=np.float32)[None], 0, 1)[0].astype(int)
    assert np.abs(strip[2] - inferno[0]).max() <= 2 and np.abs(strip[-3] - inferno[-1]).max() <= 2
    assert strip.sum(axis=1)[-3] > strip.sum(axis=1)[2] + 400
    info = demo.page.locator("#run-info").text_content()
    assert "prop" in info and "classical" in info
    timings = demo.page.locator("#timings").text_content()
    assert "inference" in timings and "queue" in timings and "round trip" in timings
    # The tele FOV drawn on the wide image is the rig the server used (zoom 2, the tele's pixel count).
    rect = demo.page.eval_on_selector("#overlay-wide rect.tele-rect",
                                      "r => ['x', 'y', 'width', 'height'].map(k => +r.getAttribute(k))")
    server_rig = TeleWideRig.for_images((h, w), tuple(ex["tele_size"][::-1]), ex["zoom"])
    x0, y0, x1, y1 = server_rig.tele_rect
    assert rect == [x0, y0, x1 - x0, y1 - y0] and list(server_rig.tele_rect) == ex["tele_rect"]
    # Focal length and baseline came with the example: the read-out is in metres, with the confidence.
    readout = demo.hover_image("#map", x0 + 40, (y0 + y1) // 2, (w, h))
    assert re.search(r"x \d+, y \d+ · disparity [\d.]+ px · depth [\d.]+ m · confidence [\d.]+", readout), readout
    # The confidence toggle shows another map (viridis, fixed 0..1 range).
    demo.page.click("label[for=view-confidence]")
    conf = demo.canvas_rgba("#map")[..., :3]
    assert not np.array_equal(conf, rgba[..., :3])
    demo.shot("street-confidence", selector="#result-card")


def test_motorcycle_pair_with_a_half_size_tele(demo: Demo) -> None:
    """The paper's test-data rig: the tele is the centred half-size crop (370x250 for a 741x500 wide),
    and zoom 2 with the server deriving the rig from the tele's size must work."""
    ex = example("motorcycle")
    assert ex["tele_size"] == [370, 250] and ex["wide_size"] == [741, 500]
    demo.open()
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("motorcycle")
    rgba = demo.canvas_rgba("#map")
    assert rgba.shape[:2] == (500, 741) and rgba[..., :3].std() > 20
    assert demo.page.input_value("#zoom") == "2" and demo.page.input_value("#tele-rect") == ""
    demo.shot("motorcycle-done")


@pytest.mark.parametrize("mode", ["sm", "side", "ds", "ds_fgs", "prop", "rgbd", "rgbd_ds", "shg", "full"])
def test_every_mode_runs_from_the_page(demo: Demo, mode: str) -> None:
    demo.open()
    # stereo auto: the service prefers classical where the mode can run with it (side, ds, ds_fgs need
    # MT-TW-SMNet either way, and report classical too); then learned, chosen explicitly
    demo.choose(mode=mode)
    demo.run_example("motorcycle")
    info = demo.page.locator("#run-info").text_content()
    assert f"Mode{mode}" in info.replace(" ", "") and "classical" in info
    demo.choose(mode=mode, stereo="learned")
    demo.run_example("motorcycle")
    info = demo.page.locator("#run-info").text_content()
    assert f"Mode{mode}" in info.replace(" ", "") and "learned" in info
    assert demo.canvas_rgba("#map").shape[:2] == (500, 741)
    assert not demo.page.is_disabled("#view-confidence")


def test_keyboard_and_screen_reader_basics(demo: Demo) -> None:
    demo.open()
    unlabelled = demo.page.evaluate("""() => [...document.querySelectorAll('input, select, button, canvas, textarea')]
        .filter(el => !(el.labels && el.labels.length) && !el.getAttribute('aria-label')
                      && !el.getAttribute('aria-labelledby') && !(el.tagName === 'BUTTON' && el.textContent.trim()))
        .map(el => el.id || el.outerHTML.slice(0, 60))""")
    assert unlabelled == []
    demo.choose(mode="prop", stereo="classical")
    demo.run_example("motorcycle")
    alts = demo.page.eval_on_selector_all("img:not([hidden])", "is => is.map(i => i.alt)")
    assert len(alts) >= 2 and all(len(a) > 10 for a in alts), alts
    # Keyboard only: focus the focus-point fields, type a point, press Enter: the bokeh renders.
    demo.page.focus("#focus-x")
    demo.page.keyboard.type("300")
    demo.page.keyboard.press("Tab")
    assert demo.page.evaluate("document.activeElement.id") == "focus-y"
    demo.page.keyboard.type("280")
    demo.page.keyboard.press("Enter")
    demo.wait_done("Bokeh")
    assert demo.page.is_visible("#img-after")
    # Focus is visible: a focused button draws a ring (box-shadow), not nothing.
    demo.page.focus("#run")
    demo.page.keyboard.press("Shift+Tab")
    demo.page.keyboard.press("Tab")
    ring = demo.page.evaluate("getComputedStyle(document.activeElement).boxShadow")
    assert demo.page.evaluate("document.activeElement.id") == "run" and ring not in ("", "none")
    demo.shot("keyboard-focus", full_page=False)


def test_drop_a_pair_onto_the_page(demo: Demo) -> None:
    """Drag and drop: files dropped on the wide and the tele areas are taken as the pair."""
    demo.open()
    for which in ("wide", "tele"):
        demo.page.evaluate("""async ([which, url]) => {
            const blob = await (await fetch(url)).blob();
            const dt = new DataTransfer();
            dt.items.add(new File([blob], `dropped_${which}.png`, {type: 'image/png'}));
            const zone = document.querySelector(`#drop-${which}`);
            zone.dispatchEvent(new DragEvent('dragover', {dataTransfer: dt, bubbles: true, cancelable: true}));
            zone.dispatchEvent(new DragEvent('drop', {dataTransfer: dt, bubbles: true, cancelable: true}));
        }""", [which, f"/static/examples/motorcycle_{which}.png"])
        demo.page.wait_for_function("([w]) => document.querySelector(`#meta-${w}`).textContent.includes('px')",
                                    arg=[which])
    assert demo.page.locator("#meta-wide").text_content().startswith("dropped_wide.png · 741×500 px")
    assert demo.page.locator("#meta-tele").text_content().startswith("dropped_tele.png · 370×250 px")
    assert demo.page.get_attribute("#img-wide", "alt").startswith("Wide image dropped_wide.png")
    # The outline follows the zoom, and an explicit tele rectangle wins over it, as on the server.
    outline = "r => ['x', 'y', 'width', 'height'].map(k => +r.getAttribute(k))"
    assert demo.page.eval_on_selector("#overlay-wide rect.tele-rect", outline) == [185, 125, 370, 250]
    demo.page.fill("#zoom", "2.5")
    assert demo.page.eval_on_selector("#overlay-wide rect.tele-rect", outline) == [222, 150, 296, 200]
    demo.page.fill("#tele-rect", "100,50,470,300")
    assert demo.page.eval_on_selector("#overlay-wide rect.tele-rect", outline) == [100, 50, 370, 250]
    demo.page.fill("#tele-rect", "")
    demo.page.fill("#zoom", "2")
    demo.choose(mode="prop", stereo="classical")
    demo.page.click("#run")
    demo.wait_done()
    assert demo.canvas_rgba("#map").shape[:2] == (500, 741)
