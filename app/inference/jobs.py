"""The jobs a worker runs, and :func:`execute`, the only place where job logic lives.

A job is a picklable, frozen description of one request: the uploaded bytes as they came (decoding
happens here, in the worker, not on the web server's event loop) and the already validated options.
:func:`execute` decodes, runs the pipeline or the renderer, and encodes the answer. Any host can run
it: the multiprocessing worker pool of this package, or a Ray Serve replica later, with the same
:func:`setup` per worker and the same :func:`execute` per job.

Domain errors (``InvalidInput``, ``RigError``, ...) propagate unchanged; the host sends them back to
the caller as the same class.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

import numpy as np

from app.errors import InvalidInput

if TYPE_CHECKING:
    from app.inference.pipeline import Pipeline

log = logging.getLogger(__name__)

MAP_OUTPUTS = ("disparity", "depth", "confidence")
SUMMARY_FORMAT = "json"
UNITS = {"disparity": "px", "depth": "m", "confidence": "1"}


@dataclass(frozen=True)
class Rig:
    """How to build the rig once the image sizes are known: an explicit rectangle wins over the zoom.
    mode 'auto' estimates it from the images around that nominal rig (``tele_x0``: a calibrated left
    edge, wide px); see :func:`app.geometry.rig_estimation.resolve_rig`."""

    zoom: float = 2.0
    tele_rect: tuple[int, int, int, int] | None = None
    mode: str = "nominal"
    tele_x0: float | None = None


@dataclass(frozen=True)
class DisparityJob:
    """wide, tele: PNG/JPEG bytes. output: disparity (wide px), depth (m; needs focal_px and
    baseline_m) or confidence ([0, 1]). format: a map format of :mod:`app.formats` or "json". work_hw: the
    working grid (h, w) the stages run on (:func:`app.geometry.working_size.work_hw_for_budget`); None or
    the wide image's size: its own size."""

    wide: bytes
    tele: bytes
    mode: str
    stereo: str
    rig: Rig = Rig()
    output: str = "disparity"
    format: str = "png16"
    focal_px: float | None = None
    baseline_m: float | None = None
    max_pixels: int | None = None
    work_hw: tuple[int, int] | None = None


@dataclass(frozen=True)
class BokehJob:
    """wide: PNG/JPEG bytes; then either tele (the disparity is computed with mode/stereo) or a
    precomputed disparity (.npy, KITTI PNG or PFM bytes, wide-sized). focus_xy in wide pixels;
    strength/max_radius None use the renderer's defaults. format: "jpeg" or "png". work_hw: as
    :class:`DisparityJob`'s; the render composites on it too (:func:`app.render.render_bokeh`)."""

    wide: bytes
    focus_xy: tuple[int, int]
    tele: bytes | None = None
    disparity: bytes | None = None
    mode: str = "prop"
    stereo: str = "classical"
    rig: Rig = Rig()
    strength: float | None = None
    max_radius: int | None = None
    format: str = "jpeg"
    max_pixels: int | None = None
    work_hw: tuple[int, int] | None = None


Job = Union[DisparityJob, BokehJob]


@dataclass(frozen=True)
class JobResult:
    """body: the encoded answer (empty for format=json, whose content is ``summary``)."""

    body: bytes
    media_type: str
    filename: str
    mode: str | None = None
    stereo: str | None = None
    models: tuple[str, ...] = ()
    timings_ms: dict[str, float] = field(default_factory=dict)
    summary: dict[str, Any] | None = None
    rig: dict[str, Any] | None = None  # the rig the answer was computed with (ResolvedRig.to_dict)
    work_hw: tuple[int, int] | None = None  # the grid it was computed (or, for a bokeh, composited) on


def setup(store: str | Path, warmup: bool = True, backend: str = "torch",
          onnx_cache: str | Path | None = None) -> Pipeline:
    """Once per worker: load and verify the model store (sha256 of every weights file), build the
    pipeline and, with ``warmup``, run each stage once and check the answer (:meth:`Pipeline.warmup`).
    ``backend`` "onnxruntime" runs the networks' ONNX graphs (exported into ``onnx_cache`` once per weights
    sha256 when the store ships none). The worker's allocator keeps the memory a request frees
    (:func:`app.inference.allocator.keep_freed_memory`). Logs where the seconds went."""
    from app.inference.allocator import keep_freed_memory

    keep_freed_memory()
    t0 = time.perf_counter()
    from app.inference.pipeline import Pipeline
    from app.inference.registry import ModelRegistry

    t_import = time.perf_counter()
    pipeline = Pipeline(ModelRegistry.load(store, backend=backend, onnx_cache=onnx_cache))
    t_load = time.perf_counter()
    phases: dict[str, Any] = {"import_ms": (t_import - t0) * 1000, "load_ms": (t_load - t_import) * 1000}
    if warmup:
        phases["warmup_ms"] = pipeline.warmup()
        t_codecs = time.perf_counter()
        _warm_codecs()
        phases["codecs_ms"] = (time.perf_counter() - t_codecs) * 1000
    log.info("pipeline set up", extra={"backend": backend, **{
        k: ({n: round(ms, 1) for n, ms in v.items()} if isinstance(v, dict) else round(v, 1))
        for k, v in phases.items()}})
    return pipeline


def _warm_codecs() -> None:
    """Decode and encode once, so the first request does not pay for the codecs' lazy imports."""
    from app.formats import encode_jpeg_rgb, encode_map, encode_png_rgb
    from app.imaging import decode_image

    img = np.zeros((16, 16, 3), np.uint8)
    decode_image(encode_png_rgb(img))
    decode_image(encode_jpeg_rgb(img))
    for fmt in ("png16", "npy", "pfm", "color"):
        encode_map(np.ones((16, 16), np.float32), fmt)


def execute(pipeline: Pipeline, job: Job) -> JobResult:
    if isinstance(job, DisparityJob):
        return _disparity(pipeline, job)
    if isinstance(job, BokehJob):
        return _bokeh(pipeline, job)
    raise TypeError(f"unknown job type {type(job).__name__}")


# -- internals ----------------------------------------------------------------------------------------
class _Clock:
    def __init__(self) -> None:
        self.ms: dict[str, float] = {}

    def __call__(self, name: str, fn):
        t0 = time.perf_counter()
        out = fn()
        self.ms[name] = self.ms.get(name, 0.0) + (time.perf_counter() - t0) * 1000
        return out


def _decode_pair(job: DisparityJob | BokehJob, clock: _Clock) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """The wide image, the tele image and the tele's own (h, w). On a reduced working grid with the nominal
    rig, whose tele the sizes alone place, the tele is decoded only as large as the grid needs (a JPEG at
    1/2, 1/4 or 1/8 scale); rig=auto matches features on the whole tele."""
    from app.geometry import TeleWideRig
    from app.geometry.working_size import is_reduced, rig_on_work_grid
    from app.imaging import decode_image, probe_image

    wide = clock("decode", lambda: decode_image(job.wide, "the wide image", job.max_pixels))
    tele_hw = probe_image(job.tele, "the tele image", job.max_pixels).hw
    min_hw = None
    if job.work_hw is not None and is_reduced(wide.shape[:2], job.work_hw) and job.rig.mode == "nominal":
        nominal = TeleWideRig.for_images(wide.shape[:2], tele_hw, job.rig.zoom, job.rig.tele_rect)
        min_hw = rig_on_work_grid(nominal, job.work_hw).tele_hw
    tele = clock("decode", lambda: decode_image(job.tele, "the tele image", job.max_pixels, min_hw))
    return wide, tele, tele_hw


def _run_pipeline(pipeline: Pipeline, job: DisparityJob | BokehJob, clock: _Clock):
    """(the wide image, the pipeline's result, the rig it ran with as :meth:`ResolvedRig.to_dict`)."""
    from app.geometry.rig_estimation import resolve_rig
    from app.inference.pipeline import PipelineRequest

    wide, tele, tele_hw = _decode_pair(job, clock)
    rig = job.rig
    resolved = clock("rig", lambda: resolve_rig(wide, tele, rig.zoom, rig.tele_rect, rig.mode, rig.tele_x0,
                                                tele_hw=tele_hw))
    result = pipeline.run(PipelineRequest(wide, resolved.tele, resolved.rig, job.mode, job.stereo, job.work_hw))
    for k, v in result.timings_ms.items():
        clock.ms[k] = clock.ms.get(k, 0.0) + v
    return wide, result, resolved.to_dict()


def summarize(values: np.ndarray, output: str) -> dict[str, Any]:
    """Summary statistics of a map over its valid (finite) pixels."""
    valid = np.isfinite(values)
    n = int(valid.sum())
    stats: dict[str, Any] = {"output": output, "unit": UNITS[output], "height": int(values.shape[0]),
                             "width": int(values.shape[1]), "valid_fraction": n / values.size}
    if n:
        v = values[valid].astype(np.float64)
        p = np.percentile(v, [5, 50, 95])
        stats.update(min=float(v.min()), max=float(v.max()), mean=float(v.mean()), p5=float(p[0]),
                     median=float(p[1]), p95=float(p[2]))
    else:
        stats.update(min=None, max=None, mean=None, p5=None, median=None, p95=None)
    return stats


def _disparity(pipeline: Pipeline, job: DisparityJob) -> JobResult:
    from app.formats import BUNDLE_FORMAT, EXTENSIONS, MEDIA_TYPES, encode_map, encode_npz
    from app.geometry import disparity_to_depth_m

    clock = _Clock()
    _, result, rig = _run_pipeline(pipeline, job, clock)
    if job.output == "confidence":
        values = result.confidence
    elif job.output == "depth":
        if job.focal_px is None or job.baseline_m is None:
            raise InvalidInput("output=depth needs focal_px and baseline_m")
        values = disparity_to_depth_m(result.disparity, job.focal_px, job.baseline_m)
    elif job.output == "disparity":
        values = result.disparity
    else:
        raise InvalidInput(f"unknown output {job.output!r}; choose one of {', '.join(MAP_OUTPUTS)}")
    meta = dict(mode=result.mode, stereo=result.stereo.value, models=tuple(result.models), rig=rig,
                work_hw=result.work_hw)
    if job.format == SUMMARY_FORMAT:
        summary = clock("encode", lambda: summarize(values, job.output))
        return JobResult(b"", MEDIA_TYPES["json"], f"{job.output}.json", timings_ms=clock.ms, summary=summary,
                         **meta)
    if job.format == BUNDLE_FORMAT:  # one request for what a viewer shows: the map and how sure it is
        maps = {job.output: values} if job.output == "confidence" else {job.output: values,
                                                                         "confidence": result.confidence}
        body = clock("encode", lambda: encode_npz(maps))
        return JobResult(body, MEDIA_TYPES[job.format], f"{job.output}.npz", timings_ms=clock.ms, **meta)
    try:
        body = clock("encode", lambda: encode_map(values, job.format))
    except ValueError as exc:
        raise InvalidInput(str(exc)) from None
    return JobResult(body, MEDIA_TYPES[job.format], f"{job.output}{EXTENSIONS[job.format]}",
                     timings_ms=clock.ms, **meta)


def _bokeh(pipeline: Pipeline, job: BokehJob) -> JobResult:
    from app.formats import encode_jpeg_rgb, encode_png_rgb
    from app.imaging import decode_disparity, decode_image
    from app.render import render_bokeh

    if (job.tele is None) == (job.disparity is None):
        raise InvalidInput("send either a tele image or a precomputed disparity, not both and not neither")
    clock = _Clock()
    meta: dict[str, Any] = {}
    if job.disparity is not None:
        wide = clock("decode", lambda: decode_image(job.wide, "the wide image", job.max_pixels))
        disparity = clock("decode", lambda: decode_disparity(job.disparity, "the disparity", job.max_pixels))
        if disparity.shape != wide.shape[:2]:
            raise InvalidInput(f"the disparity is {disparity.shape[1]}x{disparity.shape[0]}, the wide image "
                               f"{wide.shape[1]}x{wide.shape[0]}; they must be the same size")
    else:
        wide, result, rig = _run_pipeline(pipeline, job, clock)
        disparity = result.disparity
        meta = dict(mode=result.mode, stereo=result.stereo.value, models=tuple(result.models), rig=rig)
    meta["work_hw"] = tuple(job.work_hw) if job.work_hw is not None else wide.shape[:2]
    kwargs: dict[str, Any] = {}
    if job.strength is not None:
        kwargs["strength"] = job.strength
    if job.max_radius is not None:
        kwargs["max_radius"] = job.max_radius
    image = clock("render", lambda: render_bokeh(wide, disparity, job.focus_xy, work_hw=job.work_hw, **kwargs))
    if job.format == "png":
        body = clock("encode", lambda: encode_png_rgb(image))
        return JobResult(body, "image/png", "bokeh.png", timings_ms=clock.ms, **meta)
    if job.format == "jpeg":
        body = clock("encode", lambda: encode_jpeg_rgb(image))
        return JobResult(body, "image/jpeg", "bokeh.jpg", timings_ms=clock.ms, **meta)
    raise InvalidInput(f"unknown bokeh format {job.format!r}; choose jpeg or png")
