"""POST /disparity: a wide/tele pair in, a full-FOV disparity (or depth, or confidence) map out."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Query, UploadFile
from fastapi.responses import Response

from app.api.deps import RequestIdDep, ServiceDep
from app.api.problems import problem_responses
from app.api.responses import RESULT_HEADERS, binary_response, summary_response
from app.api.schemas import FusionModeName, MapFormat, MapOutput, RigMode, StereoName
from app.api.security import ClientKey, GuardedRoute
from app.geometry.working_size import MIN_WORK_PIXELS
from app.services.inference import DisparityRequest

router = APIRouter(tags=["disparity"], route_class=GuardedRoute, dependencies=[ClientKey])

_HEADERS = {k: {"description": v, "schema": {"type": "string"}} for k, v in RESULT_HEADERS.items()}

ModeQuery = Annotated[FusionModeName | None, Query(  # type: ignore[valid-type]
    description="Fusion mode; default: the service default (GET /v1/fusion-modes).")]
StereoQuery = Annotated[StereoName | None, Query(
    description="Stereo source; default: learned if the mode's learned models are loaded, else classical.")]
ZoomQuery = Annotated[float, Query(description="Tele zoom factor: the tele FOV is the centred W/zoom x H/zoom "
                                               "rectangle of the wide image (ignored with tele_rect).")]
TeleRectQuery = Annotated[str | None, Query(
    description="The tele FOV as 'x0,y0,x1,y1' in wide pixels, half-open; overrides zoom.",
    examples=["310,93,931,281"])]
RigQuery = Annotated[RigMode | None, Query(
    description="nominal (default): the tele FOV is tele_rect, else the centred W/zoom x H/zoom rectangle. auto: "
                "estimate its scale, roll and vertical offset from the two images (around that nominal rig) and "
                "rectify the tele before stereo; the X-Tele-Rig header says what was found. An estimate that "
                "cannot be trusted answers 422 saying why (pass tele_rect then). docs/rig.md.")]
WorkPixelsQuery = Annotated[int | None, Query(
    description="The working budget for this request, in pixels: a pair whose wide image has more is matched, "
                "completed and fused on the largest grid with its aspect within it, and answered at its own size "
                f"(X-Work-Size says which grid). Default: the service's (TW_WORK_PIXELS); between {MIN_WORK_PIXELS} "
                "and TW_MAX_WORK_PIXELS, else 422. Larger is slower and, past the pair's own detail, not better "
                "(docs/working-resolution.md).")]
TeleX0Query = Annotated[float | None, Query(
    description="rig=auto only: the left edge of the tele FOV at infinity in wide pixels (a per-device "
                "calibration). The horizontal offset cannot be seen in one pair; without it the nominal "
                "centred one is kept unless points at infinity disprove it.")]


@router.post(
    "/disparity",
    summary="Full-FOV disparity from a wide/tele pair",
    response_class=Response,
    responses={200: {"description": "The map: png16 = KITTI 16-bit PNG (disparity x 256, 0 = invalid), npy = "
                                    "float32 (NaN = invalid), npz = the map and its confidence (float32 arrays named after "
                                    "the output, plus confidence), pfm, color = inferno PNG, or json = summary",
                     "headers": _HEADERS,
                     "content": {"image/png": {"schema": {"type": "string", "format": "binary"}},
                                 "application/x-npy": {"schema": {"type": "string", "format": "binary"}},
                                 "application/x-npz": {"schema": {"type": "string", "format": "binary"}},
                                 "application/x-pfm": {"schema": {"type": "string", "format": "binary"}},
                                 "application/json": {"schema": {"$ref": "#/components/schemas/MapSummary"}}}},
               **problem_responses(409, 413, 415, 422, 500, 503, 504)},
)
async def post_disparity(
    service: ServiceDep,
    request_id: RequestIdDep,
    wide: Annotated[UploadFile, File(description="The wide image, PNG or JPEG.")],
    tele: Annotated[UploadFile, File(description="The tele image, PNG or JPEG, rectified to the wide one.")],
    mode: ModeQuery = None,
    stereo: StereoQuery = None,
    zoom: ZoomQuery = 2.0,
    tele_rect: TeleRectQuery = None,
    rig: RigQuery = None,
    tele_x0: TeleX0Query = None,
    format: Annotated[MapFormat | None, Query(
        description="png16 (default for disparity; refused for depth and confidence, whose values it cannot "
                    "hold), npy (default for depth and confidence), npz (the map and the confidence as "
                    "float32 arrays in one archive, for np.load), pfm, color, or json.")] = None,
    output: Annotated[MapOutput, Query(
        description="disparity in wide pixels, or depth in metres (needs focal_px and baseline_m).")]
    = MapOutput.disparity,
    confidence: Annotated[bool, Query(description="Return the confidence map ([0, 1]) instead.")] = False,
    focal_px: Annotated[float | None, Query(description="Wide camera focal length, wide pixels.")] = None,
    baseline_m: Annotated[float | None, Query(description="Wide-tele baseline, metres.")] = None,
    work_pixels: WorkPixelsQuery = None,
) -> Response:
    result = await service.disparity(DisparityRequest(
        wide=await wide.read(), tele=await tele.read(), mode=mode.value if mode else None,
        stereo=stereo.value if stereo else None, zoom=zoom, tele_rect=tele_rect,
        rig=rig.value if rig else None, tele_x0=tele_x0, format=format.value if format else None,
        output=output.value, confidence=confidence, focal_px=focal_px, baseline_m=baseline_m,
        work_pixels=work_pixels, request_id=request_id))
    if result.result.summary is not None:
        return summary_response(result)
    return binary_response(result)
