"""The service on the onnxruntime backend (TW_BACKEND=onnxruntime): real workers serve the shipped models
from their ONNX files, /v1/models says so with the files' checksums, and an answer matches PyTorch's."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import running_app
from helpers import files
from pydantic import ValidationError

from app.inference.onnx_export import TOLERANCE_PX
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.settings import Settings
from app.training.datasets import motorcycle_sample

STORE = Path(__file__).resolve().parents[2] / "model_store"
pytestmark = pytest.mark.anyio


def _png(rgb: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return buf.tobytes()


def test_backend_setting(monkeypatch, tmp_path):
    assert Settings().backend == "torch"  # the default: ONNX Runtime was slower here (docs/onnx.md)
    if not os.environ.get("CI"):
        pytest.importorskip("onnxruntime", reason="TW_BACKEND=onnxruntime needs the .[onnx] extra")
    monkeypatch.setenv("TW_BACKEND", "onnxruntime")
    monkeypatch.setenv("TW_ONNX_CACHE", str(tmp_path))
    s = Settings()
    assert s.backend == "onnxruntime" and s.onnx_cache == tmp_path
    with pytest.raises(ValidationError, match="backend"):
        Settings(backend="tensorrt")


async def test_the_service_serves_from_the_onnx_files(shipped_onnx):
    s = motorcycle_sample()
    x0, y0, x1, y1 = s.rig.tele_rect
    async with running_app(model_store=STORE, workers=1, backend="onnxruntime", onnx_cache=shipped_onnx) as (_, c):
        models = {m["name"]: m for m in (await c.get("/v1/models")).json()["models"]}
        # the hole selector is no network: it has no ONNX graph and says numpy whatever the backend
        assert models.pop("hole-selector")["backend"] == "numpy"
        expected = {card.name: card.onnx for card in
                    ModelRegistry.load(STORE, build=False, backend="onnxruntime", onnx_cache=shipped_onnx).cards()}
        assert set(models) == set(expected)
        for name, m in models.items():
            assert m["loaded"] and m["backend"] == "onnxruntime" and m["onnx"] == expected[name] != {}
        r = await c.post(f"/v1/disparity?mode=full&stereo=learned&format=npy&tele_rect={x0},{y0},{x1},{y1}",
                         files=files(wide=_png(s.wide), tele=_png(s.tele)))
        assert r.status_code == 200, r.text
    served = np.load(io.BytesIO(r.content))
    ref = Pipeline(ModelRegistry.load(STORE)).run(PipelineRequest(s.wide, s.tele, s.rig, "full", "learned")).disparity
    ok = np.isfinite(ref)
    np.testing.assert_array_equal(np.isfinite(served), ok)
    assert float(np.abs(served[ok] - ref[ok]).max()) < TOLERANCE_PX
