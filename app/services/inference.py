"""The inference service: validates a request cheaply in the web process, hands it to the job runner
(the worker pool on one machine, a Ray Serve deployment on a cluster) as one job, and returns the job's
result with its timings. It knows nothing of HTTP; it raises domain
errors, which :mod:`app.api.problems` maps to statuses.

What is checked here, before any pixel is decoded: the mode and stereo source against the loaded
models, the option combinations, the images' declared kind and size (so a decompression bomb never
reaches a decoder), the rig geometry from those sizes, the focus point and the renderer's numbers.
The worker or replica then decodes, runs and encodes (:func:`app.inference.jobs.execute`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Protocol

from app.errors import InvalidInput, ModelUnavailable
from app.formats import BUNDLE_FORMAT, MAP_FORMATS
from app.geometry import TeleWideRig
from app.geometry.rig_estimation import RIG_MODES
from app.geometry.working_size import MIN_WORK_PIXELS, rig_on_work_grid, work_hw_for_budget
from app.imaging import ImageInfo, probe_disparity, probe_image
from app.inference.jobs import MAP_OUTPUTS, SUMMARY_FORMAT, BokehJob, DisparityJob, JobResult, Rig
from app.inference.modes import FUSION_MODES, StereoSource
from app.inference.registry import ModelCard, ModelRegistry
from app.inference.worker_pool import PoolOutcome, PoolStatus
from app.settings import Settings

log = logging.getLogger(__name__)

DISPARITY_FORMATS = MAP_FORMATS + (BUNDLE_FORMAT, SUMMARY_FORMAT)
BOKEH_FORMATS = ("jpeg", "png")


@dataclass(frozen=True)
class DisparityRequest:
    wide: bytes
    tele: bytes
    mode: str | None = None
    stereo: str | None = None
    zoom: float = 2.0
    tele_rect: str | None = None
    rig: str | None = None
    tele_x0: float | None = None
    format: str | None = None
    output: str = "disparity"
    confidence: bool = False
    focal_px: float | None = None
    baseline_m: float | None = None
    work_pixels: int | None = None
    request_id: str = ""


@dataclass(frozen=True)
class BokehRequest:
    wide: bytes
    focus_x: float
    focus_y: float
    tele: bytes | None = None
    disparity: bytes | None = None
    strength: float | None = None
    max_radius: float | None = None
    mode: str | None = None
    stereo: str | None = None
    zoom: float = 2.0
    tele_rect: str | None = None
    rig: str | None = None
    tele_x0: float | None = None
    format: str = "jpeg"
    work_pixels: int | None = None
    request_id: str = ""


@dataclass(frozen=True)
class ServiceResult:
    result: JobResult
    queue_ms: float
    inference_ms: float
    output: str | None = None
    disparity_source: str | None = None   # bokeh only: computed | upload


@dataclass(frozen=True)
class StereoAvailability:
    available: bool
    reason: str | None
    models: tuple[str, ...]


@dataclass(frozen=True)
class ModeInfo:
    name: str
    description: str
    paper_row: str
    models: tuple[str, ...]
    available: bool
    reason: str | None
    stereo: dict[str, StereoAvailability]


def parse_tele_rect(text: str | None) -> tuple[int, int, int, int] | None:
    """"x0,y0,x1,y1" in wide pixels (half-open) -> a tuple, or None for no rectangle."""
    if text is None or text.strip() == "":
        return None
    parts = [p.strip() for p in text.split(",")]
    try:
        values = tuple(int(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 4:
        raise InvalidInput(f"tele_rect must be four integers 'x0,y0,x1,y1' in wide pixels, got {text!r}")
    return values  # type: ignore[return-value]


def _positive(name: str, v: float | None) -> float | None:
    if v is not None and not (math.isfinite(v) and v > 0):
        raise InvalidInput(f"{name} must be a positive finite number, got {v!r}")
    return v


class JobRunner(Protocol):
    """How a job reaches a model; the service needs nothing else of its host.

    ``run`` raises :class:`~app.errors.Overloaded` when no more jobs may wait, :class:`~app.errors.JobTimeout`
    past ``timeout_s`` (a job still waiting is then never run), :class:`~app.errors.WorkerCrashed` when
    the process running it died, or the job's own domain error unchanged. ``status`` is cheap and never
    blocks: /readyz and /metrics read it. A job whose process dies is run once more on another one;
    if that dies too, ``run`` raises :class:`~app.errors.PoisonInput`. ``drain`` starts a stop: new jobs
    get Overloaded and ``status().ready`` turns False at once, while accepted jobs finish; ``abandon``
    ends the grace period: every job not answered yet is answered Overloaded at once. Implementations: :class:`app.inference.worker_pool.WorkerPool` and
    :class:`app.deploy.ray_serve.RayJobRunner`.
    """

    async def run(self, job: Any, timeout_s: float, request_id: str = "") -> PoolOutcome: ...

    def status(self) -> PoolStatus: ...

    def drain(self) -> None: ...

    def abandon(self) -> None: ...


class InferenceService:
    """One per app: the registry (for model cards and availability), the job runner, the default mode."""

    def __init__(self, settings: Settings, registry: ModelRegistry, runner: JobRunner) -> None:
        from app.inference.availability import ModeAvailability

        self.settings = settings
        self.registry = registry
        self.runner = runner
        self._draining = False
        # The questions the workers' pipelines answer the same way (a Pipeline is a ModeAvailability), here
        # without the pipeline itself: this process runs no stage of it.
        self._modes = ModeAvailability(registry, preferred_stereo=settings.default_stereo)
        # read and verified once, as the registry's networks are
        from app.fusion.completion.hole_selector import catalogue_entry

        self._selector_entry = catalogue_entry(settings.model_store)
        # full when its models loaded, else prop: a store without weights still answers mode-less requests
        self._default_mode = self._modes.default_mode(settings.default_mode)
        if self._default_mode != settings.default_mode:
            log.warning("default mode %r cannot run with the loaded models; using %r", settings.default_mode,
                        self._default_mode)

    # -- modes and models ------------------------------------------------------------------------
    @property
    def default_mode(self) -> str:
        return self._default_mode

    def resolve(self, mode: str | None, stereo: str | None) -> tuple[str, str]:
        """The mode (service default if None) and stereo source (``settings.default_stereo`` when the mode can
        run with it, else the other, if None); raises InvalidInput or ModelUnavailable."""
        mode = mode or self._default_mode
        if mode not in FUSION_MODES:
            raise InvalidInput(f"unknown mode {mode!r}; choose one of {', '.join(FUSION_MODES)}")
        if stereo is None:
            stereo = self._modes.default_stereo(mode).value
        self._modes.check(mode, stereo)
        return mode, StereoSource(stereo).value

    def fusion_modes(self) -> list[ModeInfo]:
        out = []
        for name, fm in FUSION_MODES.items():
            per = {}
            for s in StereoSource:
                ok, reason = self._modes.availability(name, s)
                per[s.value] = StereoAvailability(ok, reason, fm.models(s))
            available = any(a.available for a in per.values())
            default_stereo = self._modes.default_stereo(name).value
            reason = None if available else "; ".join(f"stereo={k}: {v.reason}" for k, v in per.items())
            out.append(ModeInfo(name, fm.description, fm.paper_row, per[default_stereo].models, available,
                                reason, per))
        return out

    def set_default_mode(self, mode: str) -> str:
        """Later requests without a mode get ``mode``; 409 when no stereo source can run it."""
        if mode not in FUSION_MODES:
            raise InvalidInput(f"unknown mode {mode!r}; choose one of {', '.join(FUSION_MODES)}")
        reasons = [self._modes.availability(mode, s) for s in StereoSource]
        if not any(ok for ok, _ in reasons):
            raise ModelUnavailable(f"mode {mode!r} cannot be the default: "
                                   + "; ".join(r for _, r in reasons if r))
        self._default_mode = mode
        return mode

    def models(self) -> list[ModelCard]:
        """The networks' cards, then the fitted parts of the classical pipeline the store holds (the hole
        selector, which the answers' X-Models names when it ran)."""
        entry = self._selector_entry
        if entry is None:
            return self.registry.cards()
        return self.registry.cards() + [ModelCard(entry["name"], entry["version"], entry["architecture"],
                                                  "classical", entry["sha256"], entry["error"] is None,
                                                  entry["metrics"], entry["error"], backend="numpy")]

    @property
    def pool(self) -> JobRunner:
        """The runner under its single-machine name (the worker pool there)."""
        return self.runner

    def pool_status(self) -> PoolStatus:
        return self.runner.status()

    # -- stopping ----------------------------------------------------------------------------------
    @property
    def draining(self) -> bool:
        return self._draining

    def drain(self) -> None:
        """The service is stopping: refuse new jobs (503 + Retry-After) and report not ready, at once; the
        jobs already accepted go on."""
        self._draining = True
        self.runner.drain()

    def abandon(self) -> None:
        """The grace period is over: the jobs not answered yet are answered 503 (+ Retry-After) now, so that
        their clients hear it before the server closes. Blocks until they are (run it in a thread)."""
        self.runner.abandon()

    def in_flight(self) -> int:
        """Jobs accepted and not answered yet (running, or waiting for a worker)."""
        st = self.runner.status()
        return st.busy + max(0, st.queue_depth)

    # -- requests ----------------------------------------------------------------------------------
    def _probe(self, data: bytes, what: str) -> ImageInfo:
        return probe_image(data, what, self.settings.max_pixels)

    def _work_hw(self, wide: ImageInfo, work_pixels: int | None) -> tuple[int, int]:
        """The working grid of a request: its ``work_pixels`` budget, else the service's
        (``TW_WORK_PIXELS``); refused outside [MIN_WORK_PIXELS, TW_MAX_WORK_PIXELS]."""
        budget = self.settings.work_pixels if work_pixels is None else work_pixels
        lo, hi = MIN_WORK_PIXELS, self.settings.max_work_pixels
        if not lo <= budget <= hi:
            raise InvalidInput(f"work_pixels must be between {lo} and {hi} (TW_MAX_WORK_PIXELS), got {budget}: it "
                               f"is the working budget, the most pixels the stages run on (a larger pair is "
                               f"reduced to it and answered at its own size); leave it out for the service's "
                               f"{self.settings.work_pixels}")
        return work_hw_for_budget(wide.hw, budget)

    def _rig(self, wide: ImageInfo, tele: ImageInfo, zoom: float, tele_rect: str | None,
             rig: str | None = None, tele_x0: float | None = None,
             work_hw: tuple[int, int] | None = None) -> Rig:
        """The rig description a job gets. ``rig`` None is the nominal rig (tele_rect, else centred); 'auto'
        is estimated in the worker, around that nominal rig (docs/rig.md). What the sizes alone decide is
        refused here: a rig that cannot fit (on the input or on the working grid ``work_hw``), tele_x0
        without rig=auto or beside tele_rect, or off the image."""
        rect = parse_tele_rect(tele_rect)
        nominal = TeleWideRig.for_images(wide.hw, tele.hw, zoom, rect)  # raises RigError with the reason
        if work_hw is not None:
            rig_on_work_grid(nominal, work_hw)
        mode = rig or "nominal"
        if mode not in RIG_MODES:
            raise InvalidInput(f"unknown rig {rig!r}; choose one of {', '.join(RIG_MODES)}")
        if tele_x0 is not None:
            if mode != "auto":
                raise InvalidInput("tele_x0 sets the horizontal offset of an estimated rig: it needs rig=auto "
                                   "(with the nominal rig, pass the whole rectangle as tele_rect)")
            if rect is not None:
                raise InvalidInput("give tele_x0 or tele_rect, not both: with rig=auto, tele_rect's centre "
                                   "already sets the horizontal offset")
            if not (math.isfinite(tele_x0) and 0 <= tele_x0 < wide.width):
                raise InvalidInput(f"tele_x0 must be a wide-pixel column in [0, {wide.width}), got {tele_x0!r}")
        return Rig(float(zoom), rect, mode, None if tele_x0 is None else float(tele_x0))

    async def _run(self, job: Any, request_id: str) -> tuple[JobResult, float, float]:
        outcome = await self.runner.run(job, self.settings.request_timeout_s, request_id)
        return outcome.result, outcome.queue_ms, outcome.run_ms

    async def disparity(self, req: DisparityRequest) -> ServiceResult:
        output = req.output
        if output not in MAP_OUTPUTS[:2]:
            raise InvalidInput(f"unknown output {output!r}; choose disparity or depth")
        if req.confidence:
            if output == "depth":
                raise InvalidInput("confidence=true returns the confidence map; it cannot be combined with "
                                   "output=depth")
            output = "confidence"
        _positive("focal_px", req.focal_px)
        _positive("baseline_m", req.baseline_m)
        if output == "depth" and (req.focal_px is None or req.baseline_m is None):
            raise InvalidInput("output=depth needs both focal_px (wide pixels) and baseline_m (metres)")
        fmt = req.format or ("png16" if output == "disparity" else "npy")
        if fmt not in DISPARITY_FORMATS:
            raise InvalidInput(f"unknown format {fmt!r}; choose one of {', '.join(DISPARITY_FORMATS)}")
        if fmt == "png16" and output != "disparity":
            unit = "metres" if output == "depth" else "a confidence in [0, 1]"
            raise InvalidInput(f"format=png16 is KITTI's disparity encoding (value = disparity x 256, "
                               f"1/256 px steps); {output} is {unit} and would lose its precision, so it is "
                               "refused: use npy, pfm, color or json")
        mode, stereo = self.resolve(req.mode, req.stereo)
        wide = self._probe(req.wide, "the wide image")
        tele = self._probe(req.tele, "the tele image")
        work_hw = self._work_hw(wide, req.work_pixels)
        rig = self._rig(wide, tele, req.zoom, req.tele_rect, req.rig, req.tele_x0, work_hw)
        job = DisparityJob(req.wide, req.tele, mode, stereo, rig, output, fmt, req.focal_px, req.baseline_m,
                           self.settings.max_pixels, work_hw)
        result, queue_ms, run_ms = await self._run(job, req.request_id)
        return ServiceResult(result, queue_ms, run_ms, output=output)

    async def bokeh(self, req: BokehRequest) -> ServiceResult:
        from app.render import MAX_RADIUS_LIMIT
        from app.render.focus import check_focus_xy

        if req.format not in BOKEH_FORMATS:
            raise InvalidInput(f"unknown format {req.format!r}; choose one of {', '.join(BOKEH_FORMATS)}")
        if (req.tele is None) == (req.disparity is None):
            raise InvalidInput("send either a tele image (the disparity is computed) or a precomputed "
                               "disparity (.npy or KITTI 16-bit PNG), not both and not neither")
        if req.strength is not None and not (math.isfinite(req.strength) and req.strength >= 0):
            raise InvalidInput(f"strength must be a finite number >= 0, got {req.strength!r}")
        if req.max_radius is not None and not (math.isfinite(req.max_radius)
                                               and 0 <= req.max_radius <= MAX_RADIUS_LIMIT):
            raise InvalidInput(f"max_radius must be a number in [0, {MAX_RADIUS_LIMIT:g}] pixels, "
                               f"got {req.max_radius!r}")
        wide = self._probe(req.wide, "the wide image")
        focus = check_focus_xy((req.focus_x, req.focus_y), wide.hw)
        work_hw = self._work_hw(wide, req.work_pixels)
        common = dict(focus_xy=focus, strength=req.strength, max_radius=req.max_radius, format=req.format,
                      max_pixels=self.settings.max_pixels, work_hw=work_hw)
        if req.disparity is not None:
            hw = probe_disparity(req.disparity, "the disparity", self.settings.max_pixels)
            if hw != wide.hw:
                raise InvalidInput(f"the disparity is {hw[1]}x{hw[0]}, the wide image {wide.width}x{wide.height}; "
                                   "they must be the same size")
            job = BokehJob(req.wide, disparity=req.disparity, **common)
            source = "upload"
        else:
            mode, stereo = self.resolve(req.mode, req.stereo)
            tele = self._probe(req.tele, "the tele image")
            rig = self._rig(wide, tele, req.zoom, req.tele_rect, req.rig, req.tele_x0, work_hw)
            job = BokehJob(req.wide, tele=req.tele, mode=mode, stereo=stereo, rig=rig, **common)
            source = "computed"
        result, queue_ms, run_ms = await self._run(job, req.request_id)
        return ServiceResult(result, queue_ms, run_ms, disparity_source=source)
