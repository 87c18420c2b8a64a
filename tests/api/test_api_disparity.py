"""POST /v1/disparity with the tiny store: every mode with both stereo sources, every output format
decoded, the headers, depth and confidence outputs."""

from __future__ import annotations

import io
import json

import cv2
import numpy as np
import pytest

from app.formats import decode_kitti_png, decode_pfm
from app.inference.modes import AUTO_OTHER_MODE, AUTO_SMALL_SCALE_MODE, AUTO_STREET_MODE, FUSION_MODES, StereoSource
from conftest import running_app
from helpers import assert_problem, files

pytestmark = pytest.mark.anyio

MODES = [(m, s.value) for m in FUSION_MODES for s in StereoSource]


def npy(body: bytes) -> np.ndarray:
    return np.load(io.BytesIO(body), allow_pickle=False)


@pytest.mark.parametrize("mode,stereo", MODES)
async def test_every_mode_with_both_stereo_sources(tiny, pair, mode, stereo):
    r = await tiny.post(f"/v1/disparity?mode={mode}&stereo={stereo}&format=npy", files=files(pair))
    assert r.status_code == 200, r.text
    # auto answers with the mode it chose: the rendered plane is no street, and SGBM measures its 3 px over 256,
    # 1.9 px at the networks' working width: a small scale, so the anchored network (the tiny MT-TW-SMNet's
    # random stereo measures some other scale)
    ran = r.headers["x-fusion-mode"]
    if mode == "auto" and stereo == "learned":
        assert ran in (AUTO_STREET_MODE, AUTO_SMALL_SCALE_MODE, AUTO_OTHER_MODE)
    else:
        assert ran == (AUTO_SMALL_SCALE_MODE if mode == "auto" else mode)
    assert r.headers["x-stereo-source"] == stereo
    d = npy(r.content)
    assert d.shape == pair.wide.shape[:2] and d.dtype == np.float32
    valid = np.isfinite(d)
    assert valid.any()
    assert (d[valid] >= 0).all()
    needed = set(FUSION_MODES[ran].models(StereoSource(stereo)))
    used = {tag.split("@")[0] for tag in r.headers["x-models"].split(",") if tag}
    assert used == needed, (used, needed)
    assert all(tag.endswith("@0.0.0-test") for tag in r.headers["x-models"].split(",") if tag)
    if mode in ("sm", "prop") and stereo == "classical":
        # Classical matching on the rendered plane finds its true disparity inside the tele FOV.
        h, w = d.shape
        centre = d[h // 4 + 4:3 * h // 4 - 4, w // 4 + 8:3 * w // 4 - 8]
        assert abs(np.nanmedian(centre) - pair.disparity_px) < 0.5


async def test_formats_decode_and_agree(tiny, pair):
    base = "/v1/disparity?mode=prop&stereo=classical"
    out = {}
    for fmt in ("png16", "npy", "pfm", "color"):
        r = await tiny.post(f"{base}&format={fmt}", files=files(pair))
        assert r.status_code == 200, r.text
        out[fmt] = r
    d = npy(out["npy"].content)
    assert out["npy"].headers["content-type"] == "application/x-npy"
    # png16 is KITTI: round(d * 256); it round-trips within 1/256 px wherever d is valid.
    assert out["png16"].headers["content-type"] == "image/png"
    k = decode_kitti_png(out["png16"].content)
    valid = np.isfinite(d) & (d > 0)
    assert valid.mean() > 0.9
    assert np.array_equal(np.isfinite(k), valid)
    assert np.abs(k[valid] - d[valid]).max() <= 1 / 256 + 1e-6
    p = decode_pfm(out["pfm"].content)
    assert out["pfm"].content.startswith(b"Pf")
    assert np.array_equal(np.isnan(p), np.isnan(d)) and np.allclose(p[valid], d[valid])
    c = cv2.imdecode(np.frombuffer(out["color"].content, np.uint8), cv2.IMREAD_UNCHANGED)
    assert c.shape == pair.wide.shape and c.dtype == np.uint8 and c.std() > 0
    for fmt, ext in (("png16", ".png"), ("npy", ".npy"), ("pfm", ".pfm"), ("color", ".png")):
        assert out[fmt].headers["content-disposition"] == f'inline; filename="disparity{ext}"'


async def test_png16_is_the_default_format(tiny, pair):
    r = await tiny.post("/v1/disparity?mode=sm&stereo=classical", files=files(pair))
    assert r.status_code == 200
    assert r.headers["content-type"] == "image/png"
    assert decode_kitti_png(r.content).shape == pair.wide.shape[:2]


async def test_json_summary(tiny, pair):
    r = await tiny.post("/v1/disparity?mode=prop&stereo=classical&format=json", files=files(pair))
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/json"
    s = r.json()
    ref = npy((await tiny.post("/v1/disparity?mode=prop&stereo=classical&format=npy", files=files(pair))).content)
    assert (s["mode"], s["stereo"], s["output"], s["unit"]) == ("prop", "classical", "disparity", "px")
    assert (s["height"], s["width"]) == ref.shape
    assert s["valid_fraction"] == pytest.approx(np.isfinite(ref).mean())
    assert s["median"] == pytest.approx(float(np.nanmedian(ref)), abs=1e-4)
    assert s["min"] <= s["p5"] <= s["median"] <= s["p95"] <= s["max"]
    assert s["inference_ms"] > 0 and s["queue_ms"] >= 0
    assert {"decode", "pipeline", "encode"} <= set(s["timings_ms"])


async def test_depth_in_metres(tiny, pair):
    q = "/v1/disparity?mode=sm&stereo=classical"
    d = npy((await tiny.post(f"{q}&format=npy", files=files(pair))).content)
    r = await tiny.post(f"{q}&output=depth&focal_px=700&baseline_m=0.012", files=files(pair))
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/x-npy"  # npy is the default for depth
    assert r.headers["content-disposition"] == 'inline; filename="depth.npy"'
    z = npy(r.content)
    valid = np.isfinite(d) & (d > 0)
    assert np.allclose(z[valid], 700 * 0.012 / d[valid], rtol=1e-5)
    assert np.isnan(z[~valid]).all()
    r = await tiny.post(f"{q}&output=depth&focal_px=700&baseline_m=0.012&format=pfm", files=files(pair))
    assert r.status_code == 200 and np.allclose(decode_pfm(r.content)[valid], z[valid])
    s = (await tiny.post(f"{q}&output=depth&focal_px=700&baseline_m=0.012&format=json", files=files(pair))).json()
    assert s["unit"] == "m" and s["output"] == "depth"


async def test_depth_as_png16_is_refused(tiny, pair):
    r = await tiny.post("/v1/disparity?mode=sm&stereo=classical&output=depth&focal_px=700&baseline_m=0.01"
                        "&format=png16", files=files(pair))
    assert_problem(r, 422, "png16", "npy")


async def test_depth_needs_focal_and_baseline(tiny, pair):
    r = await tiny.post("/v1/disparity?mode=sm&stereo=classical&output=depth&focal_px=700", files=files(pair))
    assert_problem(r, 422, "baseline_m")
    r = await tiny.post("/v1/disparity?mode=sm&stereo=classical&output=depth&focal_px=-1&baseline_m=0.1",
                        files=files(pair))
    assert_problem(r, 422, "focal_px")


async def test_confidence_map(tiny, pair):
    r = await tiny.post("/v1/disparity?mode=prop&stereo=classical&confidence=true", files=files(pair))
    assert r.status_code == 200, r.text
    assert r.headers["x-output"] == "confidence"
    c = npy(r.content)
    assert c.shape == pair.wide.shape[:2]
    assert np.nanmin(c) >= 0 and np.nanmax(c) <= 1
    r = await tiny.post("/v1/disparity?mode=prop&stereo=classical&confidence=true&format=png16", files=files(pair))
    assert_problem(r, 422, "png16")
    r = await tiny.post("/v1/disparity?mode=prop&stereo=classical&confidence=true&format=json", files=files(pair))
    assert r.status_code == 200 and r.json()["output"] == "confidence"


async def test_npz_bundles_the_map_with_its_confidence(tiny, pair):
    """One request for what a viewer shows: the same arrays the npy requests return, in one archive."""
    q = "/v1/disparity?mode=prop&stereo=classical"
    r = await tiny.post(f"{q}&format=npz", files=files(pair))
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/x-npz"
    assert "disparity.npz" in r.headers["content-disposition"]
    with np.load(io.BytesIO(r.content), allow_pickle=False) as z:
        bundle = {k: z[k] for k in z.files}
    assert set(bundle) == {"disparity", "confidence"}
    single = npy((await tiny.post(f"{q}&format=npy", files=files(pair))).content)
    conf = npy((await tiny.post(f"{q}&confidence=true", files=files(pair))).content)
    np.testing.assert_array_equal(bundle["disparity"], single)
    np.testing.assert_array_equal(bundle["confidence"], conf)
    r = await tiny.post(f"{q}&format=npz&output=depth&focal_px=700&baseline_m=0.1", files=files(pair))
    with np.load(io.BytesIO(r.content), allow_pickle=False) as z:
        assert set(z.files) == {"depth", "confidence"}
    r = await tiny.post(f"{q}&format=npz&confidence=true", files=files(pair))
    with np.load(io.BytesIO(r.content), allow_pickle=False) as z:
        assert z.files == ["confidence"]


async def test_headers(tiny, pair):
    r = await tiny.post("/v1/disparity?mode=rgbd&stereo=learned", files=files(pair),
                        headers={"X-Request-ID": "client-id-42"})
    assert r.status_code == 200
    assert r.headers["x-request-id"] == "client-id-42"
    assert r.headers["x-models"].split(",") == ["rgbd-shg-sidenet@0.0.0-test", "mt-tw-smnet@0.0.0-test"] or \
        set(r.headers["x-models"].split(",")) == {"rgbd-shg-sidenet@0.0.0-test", "mt-tw-smnet@0.0.0-test"}
    timing = dict(part.strip().split(";dur=") for part in r.headers["server-timing"].split(","))
    assert {"queue", "inference", "decode", "pipeline", "encode", "mt-tw-smnet", "rgbd-shg-sidenet"} <= set(timing)
    assert all(float(v) >= 0 for v in timing.values())
    # A request without an id gets a fresh one; an unusable one is replaced.
    r1 = await tiny.post("/v1/disparity?mode=sm&stereo=classical", files=files(pair))
    r2 = await tiny.post("/v1/disparity?mode=sm&stereo=classical", files=files(pair),
                         headers={"X-Request-ID": "bad id with spaces"})
    assert len(r1.headers["x-request-id"]) == 32 and r2.headers["x-request-id"] != "bad id with spaces"


async def test_default_stereo_is_classical_then_learned(tiny, empty, pair):
    # both sources can run sm: the configured preference (classical by default) wins
    r = await tiny.post("/v1/disparity?mode=sm", files=files(pair))
    assert r.status_code == 200 and r.headers["x-stereo-source"] == "classical"
    # side needs MT-TW-SMNet with either source, and an empty store cannot run it: 409 naming the model
    r = await empty.post("/v1/disparity?mode=side", files=files(pair))
    assert r.status_code == 409 and "mt-tw-smnet" in r.json()["detail"]


async def test_default_stereo_setting_prefers_learned(tiny_store, pair):
    async with running_app(model_store=tiny_store, workers=1, queue_size=4, default_stereo="learned") as (_, client):
        r = await client.post("/v1/disparity?mode=sm", files=files(pair))
        assert r.status_code == 200 and r.headers["x-stereo-source"] == "learned"
        # the catalogue's models are those of the preferred source
        modes = {m["name"]: m for m in (await client.get("/v1/fusion-modes")).json()["modes"]}
        assert modes["full"]["models"] == list(FUSION_MODES["full"].models_learned)


async def test_jpeg_inputs_and_explicit_tele_rect(tiny, pair):
    H, W = pair.wide.shape[:2]
    rect = f"{W // 4},{H // 4},{W // 4 + W // 2},{H // 4 + H // 2}"
    r = await tiny.post(f"/v1/disparity?mode=prop&stereo=classical&format=npy&tele_rect={rect}",
                        files=files(pair, kind="jpeg"))
    assert r.status_code == 200, r.text
    d = npy(r.content)
    centre = d[H // 4 + 4:3 * H // 4 - 4, W // 4 + 8:3 * W // 4 - 8]
    assert abs(np.nanmedian(centre) - pair.disparity_px) < 0.75


async def test_unversioned_alias(tiny, pair):
    r = await tiny.post("/disparity?mode=sm&stereo=classical&format=json", files=files(pair))
    assert r.status_code == 200 and r.json()["mode"] == "sm"
    assert (await tiny.get("/fusion-modes")).json() == (await tiny.get("/v1/fusion-modes")).json()


async def test_request_id_in_json_logs(tiny, pair):
    import logging

    from app.services.jsonlog import JsonFormatter

    buf = io.StringIO()
    handler = logging.StreamHandler(buf)
    handler.setFormatter(JsonFormatter())
    logger = logging.getLogger("app.access")
    logger.addHandler(handler)
    try:
        r = await tiny.get("/v1/models", headers={"X-Request-ID": "log-me-7"})
    finally:
        logger.removeHandler(handler)
    assert r.status_code == 200
    lines = [json.loads(line) for line in buf.getvalue().splitlines()]
    mine = [line for line in lines if line.get("request_id") == "log-me-7"]
    assert mine and mine[0]["path"] == "/v1/models" and mine[0]["status"] == 200 and mine[0]["level"] == "INFO"
