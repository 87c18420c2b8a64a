"""Pydantic schemas of the JSON bodies (requests and responses). Binary answers (maps, images) are
described in the route's ``responses`` instead."""

from __future__ import annotations

from enum import Enum
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.inference.modes import FUSION_MODES

# Enums built from the mode table, so a new mode needs no change here and FastAPI's 422 lists the
# allowed values.
FusionModeName = Enum("FusionModeName", {name: name for name in FUSION_MODES}, type=str)  # type: ignore[misc]


class StereoName(str, Enum):
    learned = "learned"
    classical = "classical"


class MapFormat(str, Enum):
    png16 = "png16"
    npy = "npy"
    npz = "npz"
    pfm = "pfm"
    color = "color"
    json = "json"


class MapOutput(str, Enum):
    disparity = "disparity"
    depth = "depth"


class ImageFormat(str, Enum):
    jpeg = "jpeg"
    png = "png"


class RigMode(str, Enum):
    nominal = "nominal"
    auto = "auto"


class Problem(BaseModel):
    """RFC 9457 problem details."""

    type: str
    title: str
    status: int
    detail: str
    instance: str | None = None
    request_id: str | None = None
    errors: list[dict[str, Any]] | None = None


class StereoAvailabilityOut(BaseModel):
    available: bool
    reason: str | None = Field(description="Why not, naming the missing model(s); null when available.")
    models: list[str]


class FusionModeOut(BaseModel):
    name: str
    description: str
    models: list[str] = Field(description="Models needed with the stereo source a request gets by default.")
    paper_row: str
    available: bool = Field(description="True when at least one stereo source can run the mode.")
    reason: str | None = Field(description="Why the mode cannot run; null if available.")
    stereo: dict[str, StereoAvailabilityOut]


class FusionModesOut(BaseModel):
    default: str
    modes: list[FusionModeOut]


class DefaultModeIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mode: FusionModeName  # type: ignore[valid-type]


class DefaultModeOut(BaseModel):
    default: str


class ModelOut(BaseModel):
    name: str
    version: str
    architecture: str
    profile: str
    sha256: str
    loaded: bool
    metrics: dict[str, Any]
    error: str | None = Field(None, description="Why the model was not loaded; null when loaded.")
    backend: Literal["torch", "onnxruntime", "numpy"] = Field(
        "torch", description="What runs the model in the workers: for a network TW_BACKEND's, the PyTorch module or "
                             "its ONNX graphs in ONNX Runtime; numpy for a fitted part of the classical pipeline "
                             "(profile classical: the hole selector).")
    onnx: dict[str, str] = Field(
        default_factory=dict, description="With backend onnxruntime: the ONNX files that serve the model, file name "
                                          "-> sha256 (empty while the workers are still exporting them).")


class ModelsOut(BaseModel):
    models: list[ModelOut]


class RigSigma(BaseModel):
    edge_px: float = Field(description="Predicted 1-sigma error of the tele's top and bottom edges, wide px.")
    scale: float = Field(description="Predicted 1-sigma error of the scale, relative.")
    rotation_deg: float = Field(description="Predicted 1-sigma error of the roll, degrees.")


class TeleRig(BaseModel):
    """Where the tele FOV lies in the wide image: the rig the answer was computed with (also the X-Tele-Rig
    header). For rig=auto, the estimate behind it (docs/rig.md)."""

    source: str = Field(description="centred (W/zoom x H/zoom), rect (the tele_rect sent) or auto (estimated).")
    rect: list[int] = Field(description="x0, y0, x1, y1 in wide pixels, half-open: the rectangle the tele was "
                                        "computed on (rectified onto it for rig=auto).")
    tele_hw: list[int] = Field(description="Height and width of the tele image the matchers saw.")
    zoom: float = Field(description="Wide FOV over tele FOV along x.")
    rotation_deg: float = Field(description="The tele's roll against the wide rows (clockwise on screen > 0).")
    rect_px: list[float] = Field(description="The tele FOV with its roll undone, x0, y0, x1, y1 wide px, unrounded.")
    corners_px: list[list[float]] = Field(description="The tele FOV's corners in wide px, clockwise from top-left.")
    model: str | None = Field(None, description="auto: similarity, or homography when the similarity left a "
                                                "large residual.")
    x_source: str | None = Field(None, description="auto: where the horizontal offset came from: nominal, client "
                                                   "(tele_x0 or tele_rect) or scene (points at infinity).")
    matches: int | None = Field(None, description="auto: feature matches that passed the ratio test.")
    inliers: int | None = Field(None, description="auto: matches the fit explains.")
    residual_px: float | None = Field(None, description="auto: RMS vertical residual of the inliers, wide px.")
    similarity_residual_px: float | None = None
    sigma: RigSigma | None = None
    centre_px: list[float] | None = None
    scale: float | None = Field(None, description="auto: wide pixels per tele pixel.")
    tele_to_wide: list[float] | None = Field(None, description="auto: the 3x3 map at infinity, row-major, tele px "
                                                               "-> wide px.")
    time_ms: float | None = Field(None, description="auto: estimation and rectification time.")


class WorkSize(BaseModel):
    """The grid the stages ran on (the input's own size when it is within the working budget)."""

    width: int
    height: int


class MapSummary(BaseModel):
    """format=json: statistics of the map over its valid pixels, and where the time went."""

    mode: str
    stereo: str
    models: list[str]
    rig: TeleRig | None = Field(None, description="The rig the answer was computed with.")
    work_size: WorkSize | None = Field(None, description="The working grid the answer was computed on; the "
                                                         "map itself is at the input's size (width, height).")
    output: str
    unit: str
    width: int
    height: int
    valid_fraction: float
    min: float | None
    max: float | None
    mean: float | None
    median: float | None
    p5: float | None
    p95: float | None
    queue_ms: float
    inference_ms: float
    timings_ms: dict[str, float]


class Health(BaseModel):
    status: str


class WorkerOut(BaseModel):
    index: int
    pid: int | None
    state: str
    restarts: int
    error: str | None
    request_id: str | None = Field(None, description="The request the worker runs now; null when idle, and on Ray "
                                                     "(Serve does not say which replica runs which request).")


class Readiness(BaseModel):
    ready: bool
    workers: list[WorkerOut]
    queue_depth: int
    busy: int


class NotReady(Problem):
    """/readyz while not ready (starting, replacing a worker, stopping): a 503 problem whose extension
    members are the readiness fields."""

    ready: bool
    workers: list[WorkerOut]
    queue_depth: int
    busy: int
