"""POST /bokeh: a wide image refocused, from its tele partner or from a disparity the client kept."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Query, UploadFile
from fastapi.responses import Response

from app.api.deps import RequestIdDep, ServiceDep
from app.api.problems import problem_responses
from app.api.responses import RESULT_HEADERS, binary_response
from app.api.routes.disparity import (ModeQuery, RigQuery, StereoQuery, TeleRectQuery, TeleX0Query,
                                     WorkPixelsQuery, ZoomQuery)
from app.api.schemas import ImageFormat
from app.api.security import ClientKey, GuardedRoute
from app.render import DEFAULT_MAX_RADIUS, DEFAULT_STRENGTH, MAX_RADIUS_LIMIT
from app.services.inference import BokehRequest

router = APIRouter(tags=["bokeh"], route_class=GuardedRoute, dependencies=[ClientKey])

_HEADERS = {k: {"description": v, "schema": {"type": "string"}} for k, v in RESULT_HEADERS.items()}
_HEADERS["X-Disparity-Source"] = {"description": "computed (from tele) or upload (the disparity sent).",
                                  "schema": {"type": "string"}}


@router.post(
    "/bokeh",
    summary="Synthetic shallow depth of field focused at a wide pixel",
    response_class=Response,
    responses={200: {"description": "The rendered image", "headers": _HEADERS,
                     "content": {"image/jpeg": {"schema": {"type": "string", "format": "binary"}},
                                 "image/png": {"schema": {"type": "string", "format": "binary"}}}},
               **problem_responses(409, 413, 415, 422, 500, 503, 504)},
)
async def post_bokeh(
    service: ServiceDep,
    request_id: RequestIdDep,
    wide: Annotated[UploadFile, File(description="The wide image, PNG or JPEG.")],
    focus_x: Annotated[float, Query(description="Focus point x, wide pixels, in [0, W-1].")],
    focus_y: Annotated[float, Query(description="Focus point y, wide pixels, in [0, H-1].")],
    tele: Annotated[UploadFile | None, File(description="The tele image; or send disparity instead.")] = None,
    disparity: Annotated[UploadFile | None, File(
        description="A precomputed wide-sized disparity (.npy float32 or KITTI 16-bit PNG, e.g. from "
                    "POST /v1/disparity), to refocus without recomputing.")] = None,
    strength: Annotated[float, Query(description="Blur radius in pixels per pixel of disparity difference "
                                                 "from the focus, >= 0.")] = DEFAULT_STRENGTH,
    max_radius: Annotated[float, Query(description=f"Largest blur radius, pixels, in [0, {MAX_RADIUS_LIMIT:g}]."
                                       )] = DEFAULT_MAX_RADIUS,
    mode: ModeQuery = None,
    stereo: StereoQuery = None,
    zoom: ZoomQuery = 2.0,
    tele_rect: TeleRectQuery = None,
    rig: RigQuery = None,
    tele_x0: TeleX0Query = None,
    format: Annotated[ImageFormat, Query(description="jpeg or png.")] = ImageFormat.jpeg,
    work_pixels: WorkPixelsQuery = None,
) -> Response:
    result = await service.bokeh(BokehRequest(
        wide=await wide.read(), focus_x=focus_x, focus_y=focus_y,
        tele=await tele.read() if tele is not None else None,
        disparity=await disparity.read() if disparity is not None else None,
        strength=strength, max_radius=max_radius, mode=mode.value if mode else None,
        stereo=stereo.value if stereo else None, zoom=zoom, tele_rect=tele_rect,
        rig=rig.value if rig else None, tele_x0=tele_x0, format=format.value, work_pixels=work_pixels,
        request_id=request_id))
    return binary_response(result)
