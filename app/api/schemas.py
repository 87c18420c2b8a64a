"""Pydantic schemas of the JSON bodies (requests and responses). Binary answers (maps, images) are
described in the route's ``responses`` instead."""

from __future__ import annotations

from enum import Enum
from typing import Any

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


class ModelsOut(BaseModel):
    models: list[ModelOut]


class MapSummary(BaseModel):
    """format=json: statistics of the map over its valid pixels, and where the time went."""

    mode: str
    stereo: str
    models: list[str]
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


class Readiness(BaseModel):
    ready: bool
    workers: list[WorkerOut]
    queue_depth: int
    busy: int
