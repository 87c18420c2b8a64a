"""GET /v1/fusion-modes, PUT /v1/fusion-modes/default, GET /v1/models; the empty store; health and
metrics."""

from __future__ import annotations

import pytest

from app.inference.modes import FUSION_MODES
from helpers import ADMIN, assert_problem, files

pytestmark = pytest.mark.anyio

CLASSICAL_ONLY = {"sm", "prop"}  # the modes that need no model with stereo=classical


async def test_fusion_modes_with_every_model(tiny):
    r = await tiny.get("/v1/fusion-modes")
    assert r.status_code == 200
    body = r.json()
    assert body["default"] == "auto"  # every model is loaded
    assert [m["name"] for m in body["modes"]] == list(FUSION_MODES)
    for m in body["modes"]:
        fm = FUSION_MODES[m["name"]]
        assert m["available"] is True and m["reason"] is None
        assert m["description"] == fm.description and m["paper_row"] == fm.paper_row
        assert m["models"] == list(fm.models_classical)  # classical is the default source when it can run
        assert m["stereo"]["learned"] == {"available": True, "reason": None, "models": list(fm.models_learned)}
        assert m["stereo"]["classical"]["available"] is True


async def test_models(tiny, tiny_store):
    import json

    r = await tiny.get("/v1/models")
    assert r.status_code == 200
    models = {m["name"]: m for m in r.json()["models"]}
    assert set(models) == {"mt-tw-smnet", "rgbd-shg-sidenet", "rgbd-shg-sidenet-allkinds", "shg-fusion", "hole-selector"}
    # the fitted part of the classical pipeline the store holds, as its manifest says, after the networks
    selector = models.pop("hole-selector")
    manifest = json.loads(next((tiny_store / "classical" / "hole-selector").glob("*/manifest.json")).read_text())
    assert r.json()["models"][-1]["name"] == "hole-selector"
    assert selector["version"] == manifest["version"] and selector["sha256"] == manifest["sha256"]
    assert selector["loaded"] is True and selector["error"] is None and selector["backend"] == "numpy"
    assert selector["profile"] == "classical" and selector["metrics"]["cv_fov_d1_hole_selector"]
    for name, m in models.items():
        manifest = json.loads((tiny_store / name / "0.0.0-test" / "manifest.json").read_text())
        assert m["version"] == "0.0.0-test" and m["profile"] == "tiny" and m["loaded"] is True
        assert m["architecture"] == manifest["architecture"] and m["sha256"] == manifest["sha256"] and len(m["sha256"]) == 64
        assert m["error"] is None and isinstance(m["metrics"], dict)


async def test_empty_store_modes(empty):
    body = (await empty.get("/v1/fusion-modes")).json()
    for m in body["modes"]:
        learned, classical = m["stereo"]["learned"], m["stereo"]["classical"]
        assert learned["available"] is False and "mt-tw-smnet" in learned["reason"]
        assert classical["available"] is (m["name"] in CLASSICAL_ONLY)
        assert m["available"] is (m["name"] in CLASSICAL_ONLY)
        if m["name"] in CLASSICAL_ONLY:
            assert m["reason"] is None and m["models"] == []
        else:
            assert m["reason"] and "not in the model store" in m["reason"]
    assert (await empty.get("/v1/models")).json() == {"models": []}


@pytest.mark.parametrize("mode", list(FUSION_MODES))
async def test_empty_store_classical_runs_and_others_409(empty, pair, mode):
    r = await empty.post(f"/v1/disparity?mode={mode}&stereo=classical&format=json", files=files(pair))
    if mode in CLASSICAL_ONLY:
        assert r.status_code == 200, r.text
        assert r.json()["models"] == [] and r.headers["x-models"] == ""
    else:
        needed = FUSION_MODES[mode].models_classical
        assert_problem(r, 409, *needed)
    r = await empty.post(f"/v1/disparity?mode={mode}&stereo=learned", files=files(pair))
    assert_problem(r, 409, "mt-tw-smnet")


async def test_empty_store_default_stereo_is_classical(empty, pair):
    r = await empty.post("/v1/disparity?mode=sm&format=json", files=files(pair))
    assert r.status_code == 200 and r.headers["x-stereo-source"] == "classical"
    r = await empty.post("/v1/disparity", files=files(pair))  # full cannot run without models: prop
    assert r.status_code == 200 and r.headers["x-fusion-mode"] == "prop"


async def test_switch_default_mode(tiny, pair):
    before = (await tiny.get("/v1/fusion-modes")).json()["default"]
    try:
        r = await tiny.put("/v1/fusion-modes/default", json={"mode": "ds"}, headers=ADMIN)
        assert r.status_code == 200 and r.json() == {"default": "ds"}
        assert (await tiny.get("/v1/fusion-modes")).json()["default"] == "ds"
        r = await tiny.post("/v1/disparity?format=json", files=files(pair))
        assert r.status_code == 200 and r.headers["x-fusion-mode"] == "ds"
        body = assert_problem(await tiny.put("/v1/fusion-modes/default", json={"mode": "nope"}, headers=ADMIN),
                              422, "mode")
        assert "'prop'" in body["detail"] and "'full'" in body["detail"]
        assert_problem(await tiny.put("/v1/fusion-modes/default", json={}, headers=ADMIN), 422, "mode")
        assert (await tiny.get("/v1/fusion-modes")).json()["default"] == "ds"
    finally:  # the app is shared: later tests see the default it started with
        assert (await tiny.put("/v1/fusion-modes/default", json={"mode": before}, headers=ADMIN)).status_code == 200


async def test_default_mode_unavailable_is_409(empty):
    before = (await empty.get("/v1/fusion-modes")).json()["default"]
    r = await empty.put("/v1/fusion-modes/default", json={"mode": "full"}, headers=ADMIN)
    assert_problem(r, 409, "rgbd-shg-sidenet")
    r = await empty.put("/v1/fusion-modes/default", json={"mode": "sm"}, headers=ADMIN)  # classical sm runs
    assert r.status_code == 200
    assert (await empty.put("/v1/fusion-modes/default", json={"mode": before}, headers=ADMIN)).status_code == 200


async def test_health_ready_and_metrics(tiny, pair):
    assert (await tiny.get("/healthz")).json() == {"status": "ok"}
    r = await tiny.get("/readyz")
    assert r.status_code == 200
    ready = r.json()
    assert ready["ready"] is True and len(ready["workers"]) == 1 and ready["workers"][0]["state"] == "ready"
    assert (await tiny.post("/v1/disparity?mode=sm&stereo=classical", files=files(pair))).status_code == 200
    assert (await tiny.post("/v1/disparity?mode=bogus", files=files(pair))).status_code == 422
    m = await tiny.get("/metrics")
    assert m.status_code == 200 and m.headers["content-type"].startswith("text/plain")
    text = m.text
    assert 'tw_requests_total{endpoint="/v1/disparity",mode="sm",status="200"}' in text
    assert 'tw_requests_total{endpoint="/v1/disparity",mode="invalid",status="422"}' in text
    assert 'tw_request_duration_seconds_bucket{endpoint="/v1/disparity",le="0.5",mode="sm"}' in text
    for name in ("tw_queue_depth 0.0", "tw_workers_busy 0.0", "tw_workers_ready 1.0", "tw_rejections_total 0.0",
                 'tw_jobs_total{outcome="completed"}', "tw_worker_restarts_total 0.0"):
        assert name in text, name


async def test_unknown_route_is_problem_json(tiny):
    assert_problem(await tiny.get("/v1/nothing-here"), 404)
    assert_problem(await tiny.get("/v1/disparity"), 405)
