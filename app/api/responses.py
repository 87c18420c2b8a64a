"""Turning a service result into an HTTP response: the body and the documented headers."""

from __future__ import annotations

import json
import re

from fastapi.responses import JSONResponse, Response

from app.geometry.working_size import format_hw
from app.services.inference import ServiceResult

_TOKEN = re.compile(r"[^A-Za-z0-9!#$%&'*+.^_`|~-]")

# Headers a client reads; listed here so the OpenAPI document and the responses agree.
RESULT_HEADERS = {
    "X-Request-ID": "The request's id: the client's X-Request-ID if it sent a valid one (1-128 of "
                    "A-Z a-z 0-9 . _ : - =), else a new one. Also in every log line about the request.",
    "X-Fusion-Mode": "The fusion mode that ran.",
    "X-Stereo-Source": "learned or classical.",
    "X-Models": "The models that ran, as name@version, comma-separated (empty when none did).",
    "Server-Timing": "queue (waiting for a worker), inference (inside the worker) and each stage, in ms.",
    "Content-Disposition": "inline, with a filename such as disparity.png, depth.npy or bokeh.jpg.",
    "X-Work-Size": "The working grid the stages ran on, as WxH pixels: the input's own size when it has at most "
                   "the working budget's pixels (TW_WORK_PIXELS, or the request's work_pixels), else the largest "
                   "grid with its aspect within that budget. The answer is at the input's size either way.",
    "X-Tele-Rig": "The rig the answer was computed with, as compact JSON (the TeleRig schema): source "
                  "(centred, rect or auto), rect (x0,y0,x1,y1 wide px, half-open), zoom, rotation_deg, "
                  "corners_px and, for rig=auto, the estimate (inliers, residual_px, model, x_source, ...).",
}


def _server_timing(res: ServiceResult) -> str:
    parts = [f"queue;dur={res.queue_ms:.1f}", f"inference;dur={res.inference_ms:.1f}"]
    for name, ms in res.result.timings_ms.items():
        parts.append(f"{_TOKEN.sub('_', name)};dur={ms:.1f}")
    return ", ".join(parts)


def result_headers(res: ServiceResult) -> dict[str, str]:
    r = res.result
    headers = {"Server-Timing": _server_timing(res),
               "Content-Disposition": f'inline; filename="{r.filename}"'}
    if r.mode is not None:
        headers["X-Fusion-Mode"] = r.mode
        headers["X-Stereo-Source"] = r.stereo or ""
        headers["X-Models"] = ",".join(r.models)
    if res.output is not None:
        headers["X-Output"] = res.output
    if res.disparity_source is not None:
        headers["X-Disparity-Source"] = res.disparity_source
    if r.work_hw is not None:
        headers["X-Work-Size"] = format_hw(r.work_hw)
    if r.rig is not None:
        headers["X-Tele-Rig"] = json.dumps(r.rig, separators=(",", ":"), allow_nan=False)
    return headers


def binary_response(res: ServiceResult) -> Response:
    return Response(res.result.body, media_type=res.result.media_type, headers=result_headers(res))


def summary_response(res: ServiceResult) -> JSONResponse:
    r = res.result
    work_size = None if r.work_hw is None else {"width": int(r.work_hw[1]), "height": int(r.work_hw[0])}
    body = {"mode": r.mode, "stereo": r.stereo, "models": list(r.models), "rig": r.rig, "work_size": work_size,
            **(r.summary or {}),
            "queue_ms": round(res.queue_ms, 3), "inference_ms": round(res.inference_ms, 3),
            "timings_ms": {k: round(v, 3) for k, v in r.timings_ms.items()}}
    return JSONResponse(body, headers=result_headers(res))
