"""openapi.yaml is the contract: it must equal what the app serves. Regenerate it with
``python -m app openapi`` after an intended API change."""

from __future__ import annotations

import json

import pytest
import yaml

from app.api.export_openapi import OPENAPI_PATH, export
from app.main import create_app
from app.settings import Settings


def test_openapi_yaml_matches_the_app():
    committed = yaml.safe_load(OPENAPI_PATH.read_text())
    served = json.loads(json.dumps(create_app(Settings()).openapi()))
    assert committed == served, "openapi.yaml is out of date: run python -m app openapi"
    assert export(check=True) == 0


def test_contract_content():
    doc = yaml.safe_load(OPENAPI_PATH.read_text())
    paths = doc["paths"]
    assert set(paths) == {"/v1/disparity", "/v1/bokeh", "/v1/fusion-modes", "/v1/fusion-modes/default",
                          "/v1/models", "/healthz", "/readyz", "/metrics"}
    post = paths["/v1/disparity"]["post"]
    assert set(post["requestBody"]["content"]) == {"multipart/form-data"}
    assert {p["name"] for p in post["parameters"]} == {"mode", "stereo", "zoom", "tele_rect", "rig", "tele_x0",
                                                      "format", "output", "confidence", "focal_px", "baseline_m",
                                                      "work_pixels"}
    ok = post["responses"]["200"]
    assert {"X-Request-ID", "X-Fusion-Mode", "X-Stereo-Source", "X-Models", "Server-Timing",
            "Content-Disposition", "X-Tele-Rig", "X-Work-Size"} <= set(ok["headers"])
    for status in ("409", "413", "415", "422", "503", "504"):
        assert "application/problem+json" in post["responses"][status]["content"]
    bokeh = {p["name"]: p for p in paths["/v1/bokeh"]["post"]["parameters"]}
    assert bokeh["focus_x"]["required"] and bokeh["focus_y"]["required"] and "work_pixels" in bokeh
    assert "Problem" in doc["components"]["schemas"] and "MapSummary" in doc["components"]["schemas"]


def test_contract_declares_who_may_call_what():
    doc = yaml.safe_load(OPENAPI_PATH.read_text())
    schemes = doc["components"]["securitySchemes"]
    assert schemes["AdminToken"] == {**schemes["AdminToken"], "type": "http", "scheme": "bearer"}
    assert schemes["ClientBearer"] == {**schemes["ClientBearer"], "type": "http", "scheme": "bearer"}
    assert schemes["ApiKey"] == {**schemes["ApiKey"], "type": "apiKey", "in": "header", "name": "X-API-Key"}
    put = doc["paths"]["/v1/fusion-modes/default"]["put"]
    assert put["security"] == [{"AdminToken": []}]  # required: closed without the token
    assert {"401", "403"} <= set(put["responses"]) and "WWW-Authenticate" in put["responses"]["401"]["headers"]
    for path, method in (("/v1/disparity", "post"), ("/v1/bokeh", "post"), ("/v1/fusion-modes", "get"),
                         ("/v1/models", "get")):
        op = doc["paths"][path][method]
        # either scheme, or none at all when the server has no keys
        assert op["security"] == [{"ApiKey": []}, {"ClientBearer": []}, {}], path
        assert "WWW-Authenticate" in op["responses"]["401"]["headers"] and "403" not in op["responses"], path
    for path in ("/healthz", "/readyz", "/metrics"):
        assert "security" not in doc["paths"][path]["get"] and "401" not in doc["paths"][path]["get"]["responses"]


def test_check_fails_on_a_stale_file(tmp_path):
    stale = tmp_path / "openapi.yaml"
    stale.write_text("openapi: 3.1.0\npaths: {}\n")
    assert export(stale, check=True) == 1
    assert export(stale) == 0 and export(stale, check=True) == 0


@pytest.mark.parametrize("kwargs,needle", [
    ({"workers": 0}, "workers"),
    ({"threads_per_worker": 0}, "threads_per_worker"),
    ({"queue_size": -1}, "queue_size"),
    ({"request_timeout_s": 0}, "request_timeout_s"),
    ({"request_timeout_s": float("inf")}, "request_timeout_s"),
    ({"max_upload_bytes": 10}, "max_upload_bytes"),
    ({"max_pixels": 100}, "max_pixels"),
    ({"default_mode": "magic"}, "unknown fusion mode"),
    ({"start_method": "teleport"}, "start_method"),
    ({"model_store": "/no/such/folder"}, "is not a folder"),
    ({"no_such_setting": 1}, "no_such_setting"),
])
def test_settings_refuse_nonsense(kwargs, needle):
    from pydantic import ValidationError

    with pytest.raises(ValidationError) as e:
        Settings(**kwargs)
    assert needle in str(e.value)


def test_settings_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("TW_MODEL_STORE", str(tmp_path))
    monkeypatch.setenv("TW_WORKERS", "2")
    monkeypatch.setenv("TW_DEFAULT_MODE", "sm")
    monkeypatch.setenv("TW_REQUEST_TIMEOUT_S", "12.5")
    s = Settings()
    assert (s.model_store, s.workers, s.default_mode, s.request_timeout_s) == (tmp_path, 2, "sm", 12.5)
    monkeypatch.setenv("TW_WORKERS", "zero")
    with pytest.raises(ValueError):
        Settings()


def test_settings_defaults_serve_the_shipped_store():
    from pathlib import Path

    s = Settings()
    assert s.model_store == Path(__file__).resolve().parents[2] / "model_store"
    assert s.default_mode == "auto" and s.default_stereo == "classical" and s.start_method == "spawn"


def test_threads_follow_the_cpus_the_process_has(monkeypatch):
    """Unset, threads_per_worker is an equal share of the CPUs available to the process (affinity and
    cgroup quota), never more in total; set, it wins."""
    from app.inference import cpu_budget

    monkeypatch.setattr(cpu_budget, "available_cpus", lambda: 3)
    monkeypatch.setattr("app.settings.available_cpus", lambda: 3)
    assert Settings().worker_threads == 3
    assert Settings(workers=2).worker_threads == 1
    assert Settings(workers=4).worker_threads == 1
    assert Settings(workers=2, threads_per_worker=2).worker_threads == 2
    monkeypatch.setenv("TW_THREADS_PER_WORKER", "5")
    assert Settings().worker_threads == 5
    assert Settings().worker_threads * Settings().workers == 5
