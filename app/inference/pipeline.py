"""The fusion-mode pipeline: one wide/tele pair in, one full-FOV disparity and confidence out.

Each mode of :data:`app.inference.modes.FUSION_MODES` is a composition of a few stages (stereo, the
single-image branch, the classical completion, RGBD-SHG-SIDENet, SHG-Fusion, decision selection, the
FGS seam). A :class:`_Run` memoises every stage, so a network output that two stages share is computed
once per request, and MT-TW-SMNet's shared feature extractor runs once for both of its branches.

A request that names a working grid smaller than its wide image runs every stage on that grid and gets its
answer back at the input size (:mod:`app.inference.working_resolution`); any other runs at its own size.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from app.errors import InvalidInput, ModelIntegrityError
from app.fusion.classical_stereo import SgbmConfig, classical_stereo, stereo_region
from app.fusion.completion import (
    CompletionConfig,
    close_centre_holes,
    complete_surround,
    completion_from_record,
    street_parts,
    street_scene,
)
from app.fusion.completion.hole_selector import HoleSelector, shipped_selector
from app.fusion.decision import Source, decision_select
from app.fusion.scale import measured_scale
from app.fusion.seam import SeamConfig, smooth_seam
from app.fusion.sparse import sample_sparse
from app.fusion.upsampling import UpsampleConfig
from app.geometry import TeleWideRig
from app.geometry.work_grid import work_scale
from app.geometry.working_size import is_reduced
from app.inference.availability import ModeAvailability
from app.inference.modes import (
    AUTO_OTHER_MODE,
    AUTO_SMALL_SCALE_MODE,
    AUTO_SMALL_SCALE_PX,
    AUTO_STREET_MODE,
    FUSION_MODES,
    MT_TW_SMNET,
    RGBD_ALLKINDS,
    RGBD_SIDENET,
    SHG_FUSION,
    StereoSource,
)
from app.inference.predictor import MapEstimate
from app.inference.registry import ModelRegistry
from app.inference.working_resolution import from_work_grid, to_work_grid

# Which stages of MT-TW-SMNet each mode reads, so that one forward pass computes exactly those.
_NEEDS_SIDE = {"side", "ds", "ds_fgs"}


@dataclass(frozen=True)
class PipelineRequest:
    """wide: (H, W, 3) uint8 RGB; tele: (h, w, 3) uint8 RGB; rig: where the tele FOV lies. work_hw: the
    (h, w) grid the stages run on (:func:`app.geometry.working_size.work_hw_for_budget`); None or the wide
    image's own size runs them at that size. With a smaller grid the tele may come at a reduced size
    (:func:`app.inference.working_resolution.to_work_grid`)."""

    wide: np.ndarray
    tele: np.ndarray
    rig: TeleWideRig
    mode: str
    stereo: StereoSource = StereoSource.learned
    work_hw: tuple[int, int] | None = None


@dataclass(frozen=True)
class PipelineResult:
    """disparity: (H, W) float32 in wide pixels, NaN = invalid; confidence: (H, W) float32 in [0, 1];
    work_hw: the (h, w) grid the stages ran on (the wide image's own size when it was not reduced)."""

    disparity: np.ndarray
    confidence: np.ndarray
    mode: str
    stereo: StereoSource
    models: tuple[str, ...]
    timings_ms: dict[str, float] = field(default_factory=dict)
    work_hw: tuple[int, int] | None = None


def _select(centre: MapEstimate, surround: MapEstimate, rig: TeleWideRig, region: np.ndarray) -> MapEstimate:
    disp, source = decision_select(centre.disparity, surround.disparity, rig, region)
    conf = np.where(source == Source.centre, centre.confidence,
                    np.where(source == Source.surround, surround.confidence, 0)).astype(np.float32)
    return MapEstimate(disp, conf)


class Pipeline(ModeAvailability):
    """Runs fusion modes with the models of a registry. Stateless between requests."""

    def __init__(self, registry: ModelRegistry, classical: SgbmConfig | None = None,
                 surround: CompletionConfig | None = None, seam: SeamConfig | None = None,
                 preferred_stereo: StereoSource | str = StereoSource.classical,
                 upsample: UpsampleConfig | None = None, hole_selector: HoleSelector | None | str = "shipped") -> None:
        """``hole_selector``: what closes a street's FOV holes under ``centre_holes='learned'``; "shipped":
        the one in the registry's model store (:func:`shipped_selector`; the repository's for an empty
        registry), or None for the fixed closing."""
        super().__init__(registry, preferred_stereo)
        self.hole_selector = shipped_selector(registry.store) if hole_selector == "shipped" else hole_selector
        self.classical = classical or SgbmConfig()
        self.surround = surround or CompletionConfig()
        self.seam = seam or SeamConfig()
        self.upsample = upsample or UpsampleConfig()
        self._prior_completions: dict[str, CompletionConfig] = {}

    def prior_completion(self, pred) -> CompletionConfig:
        """The completion settings a model's prior was trained with (its manifest's ``prior_completion``),
        or the pipeline's own when it records none; parsed once per model (about 2 ms a request otherwise)."""
        if pred.tag not in self._prior_completions:
            stored = pred.manifest.preprocessing.prior_completion
            self._prior_completions[pred.tag] = completion_from_record(stored) if stored else self.surround
        return self._prior_completions[pred.tag]

    def run(self, request: PipelineRequest) -> PipelineResult:
        self.check(request.mode, request.stereo)
        t0 = time.perf_counter()
        full_size = request
        reduced = request.work_hw is not None and is_reduced(request.rig.wide_hw, request.work_hw)
        if reduced:
            pair = to_work_grid(request.wide, request.tele, request.rig, request.work_hw)
            request = replace(request, wide=pair.wide, tele=pair.tele, rig=pair.rig, work_hw=None)
        run = _Run(self, request, reduced)
        if reduced:
            run.timings_ms["downscale"] = (time.perf_counter() - t0) * 1000
        mode = run.resolved_mode(request.mode)
        est = run.mode_output(mode)
        if reduced:
            est = run._timed("upsample", lambda: from_work_grid(est, full_size.wide, self.upsample))
        run.timings_ms["pipeline"] = (time.perf_counter() - t0) * 1000
        return PipelineResult(est.disparity, est.confidence, mode, StereoSource(request.stereo),
                              tuple(run.models_used), dict(run.timings_ms), tuple(request.rig.wide_hw))

    def run_modes(self, request: PipelineRequest, modes: list[str]) -> dict[str, PipelineResult]:
        """Several modes of one pair from one run, so the stages they share (the stereo, the completion,
        the networks) are computed once: what an evaluation of many modes on many pairs needs.
        ``request.mode`` is ignored; each result's ``mode`` is the one that answered (``auto`` resolved)."""
        for mode in modes:
            self.check(mode, request.stereo)
        # the request's mode tells MT-TW-SMNet which branches to run: one that needs every branch asked for
        needs_side = [m for m in modes if m in _NEEDS_SIDE]
        stand_in = ("ds" if set(modes) - {"side"} else "side") if needs_side else modes[0]
        run = _Run(self, replace(request, mode=stand_in))
        out = {}
        for mode in modes:
            resolved = run.resolved_mode(mode)
            est = run.mode_output(resolved)
            out[mode] = PipelineResult(est.disparity, est.confidence, resolved, StereoSource(request.stereo),
                                       tuple(run.models_used), dict(run.timings_ms))
        return out

    def prop_variants(self, request: PipelineRequest, completions: dict[str, CompletionConfig]) -> dict[str, MapEstimate]:
        """The ``prop`` answer of one pair under several completion settings, from one stereo run: what a
        search over the completion's settings needs."""
        run = _Run(self, replace(request, mode="prop"))
        return {name: _select(run.centre, run.completion_with(config), run.rig, run.stereo_region)
                for name, config in completions.items()}

    # Three runs reach every stage a request can use: the classical stereo, the completion and both fusion
    # networks (full, or prop when those networks are missing), the all-kinds RGBD-SHG-SIDENet (anchored_ds),
    # and MT-TW-SMNet's two branches with the FGS seam (ds_fgs). Running every mode with both sources
    # instead cost 18 pipeline runs per worker.
    _WARMUP_RUNS = ((("full", StereoSource.classical), ("prop", StereoSource.classical)),
                    (("anchored_ds", StereoSource.classical),),
                    (("ds_fgs", StereoSource.learned),))

    def warmup(self, hw: tuple[int, int] = (116, 384)) -> dict[str, float]:
        """Runs each stage once on a small textured pair and checks the answer, so that a worker is ready
        only with models that run, and the first request does not pay the one-time costs (lazy imports,
        first-call allocations, oneDNN's kernels for a new input shape). Returns ms per run.

        116x384 is the aspect of a 1242x375 (KITTI) pair at the networks' 384-px working width: the
        networks see exactly the tensor shapes of such a request, at the cost of one real pass, while
        the classical stages (which run at the input's own size) stay cheap."""
        rng = np.random.default_rng(0)
        wide = rng.integers(0, 255, size=hw + (3,), dtype=np.uint8)
        rig = TeleWideRig.centred(hw)
        tele = np.ascontiguousarray(np.repeat(np.repeat(wide[rig.slices], 2, 0), 2, 1)[: hw[0], : hw[1]])
        rig = TeleWideRig.centred(hw, tele_hw=tele.shape[:2])
        timings: dict[str, float] = {}
        for group in self._WARMUP_RUNS:
            choice = next(((m, s) for m, s in group if self.availability(m, s)[0]), None)
            if choice is None:
                continue
            t0 = time.perf_counter()
            result = self.run(PipelineRequest(wide, tele, rig, *choice))
            timings[f"{choice[0]}/{choice[1].value}"] = (time.perf_counter() - t0) * 1000
            if not (np.isfinite(result.confidence).all() and np.isfinite(result.disparity).any()):
                raise ModelIntegrityError(f"the warm-up of mode {choice[0]} with stereo={choice[1].value} gave a "
                                          f"non-finite answer; models: {', '.join(result.models) or 'none'}")
        # and a pair larger than the working budget: down to a working grid, the answer back up
        t0 = time.perf_counter()
        self.run(PipelineRequest(wide, tele, rig, "prop", StereoSource.classical, (hw[0] // 2, hw[1] // 2)))
        timings["prop/classical on a working grid"] = (time.perf_counter() - t0) * 1000
        return timings


class _Run:
    """The memoised stages of one request."""

    def __init__(self, pipeline: Pipeline, request: PipelineRequest, reduced: bool = False) -> None:
        self.p = pipeline
        self.req = request
        self.rig = request.rig
        # a pair on a reduced working grid searches a range that follows the grid (SgbmConfig.on_work_grid)
        self.classical = pipeline.classical.on_work_grid(request.rig.wide_hw) if reduced else pipeline.classical
        self.learned = StereoSource(request.stereo) == StereoSource.learned
        self.timings_ms: dict[str, float] = {}
        self.models_used: list[str] = []
        self._other_completions: dict[str, MapEstimate] = {}
        self._closings: dict[tuple, MapEstimate] = {}
        self._other_parts: dict = {}
        self._rgbd: dict[str, MapEstimate] = {}

    def _timed(self, name: str, fn):
        t0 = time.perf_counter()
        out = fn()
        self.timings_ms[name] = self.timings_ms.get(name, 0.0) + (time.perf_counter() - t0) * 1000
        return out

    def _model(self, name: str):
        pred = self.p.registry.get(name)
        if pred.tag not in self.models_used:
            self.models_used.append(pred.tag)
        return pred

    # -- stages -----------------------------------------------------------------------------------
    @cached_property
    def _mt(self) -> tuple[MapEstimate | None, MapEstimate | None]:
        need_side = self.req.mode in _NEEDS_SIDE
        need_sm = self.learned and self.req.mode != "side"
        pred = self._model(MT_TW_SMNET)
        return self._timed(MT_TW_SMNET, lambda: pred.stereo_and_side(
            self.req.wide, self.req.tele, self.rig, run_sm=need_sm, run_side=need_side))

    @cached_property
    def stereo(self) -> MapEstimate:
        """The stereo estimate: learned over the full wide FOV, classical inside the tele FOV and the band
        right of it that the tele image also sees (:func:`stereo_region`)."""
        if self.learned:
            return self._mt[0]
        disp, conf = self._timed("sgbm", lambda: classical_stereo(self.req.wide, self.req.tele, self.rig,
                                                                  self.classical))
        return MapEstimate(disp, conf)

    @cached_property
    def stereo_region(self) -> np.ndarray:
        """Where the stereo estimate is measured and trusted: the tele FOV for the learned stereo (its
        surround is the single-image branch's guess), the FOV and its right band for SGBM."""
        return self.rig.tele_mask() if self.learned else stereo_region(self.classical, self.rig)

    @cached_property
    def centre(self) -> MapEstimate:
        """The stereo estimate restricted to :attr:`stereo_region` (NaN outside)."""
        inside = self.stereo_region
        return MapEstimate(np.where(inside, self.stereo.disparity, np.nan).astype(np.float32),
                           np.where(inside, self.stereo.confidence, 0).astype(np.float32))

    @cached_property
    def decision_centre(self) -> MapEstimate:
        """What decision selection keeps inside the tele FOV: the stereo estimate, with SGBM's holes closed
        by a match in their row as ``prop`` closes them (``centre_holes``: by default the farther of the two
        neighbours, since an occluded pixel belongs to the surface behind). Most holes are occlusions beside
        a near object and the strip along the FOV's left edge whose match leaves the tele image; on the real
        validation split the row closes them better than the networks do (D1 on KITTI's holes 37.2 %
        against SHG-Fusion's 42.0 %, Middlebury 29.4 against 30.1 %). In a street the strip along the FOV's
        left edge that the tele does not see takes the street side's values (:func:`street_strip`), as in
        the completion, and a hole beside a car is bounded by its column (``background_column``). The
        learned stereo has no holes."""
        if self.learned:
            return self.centre
        return self._closed(self.p.surround)

    def _closed(self, config: CompletionConfig) -> MapEstimate:
        """The centre with the FOV's holes closed as ``config`` closes them (:func:`close_centre_holes`),
        memoised per hole settings: the networks' prior may close them by the row alone (their manifests'
        settings), the pipeline's own by the row and then the hole selector, which starts from the first."""
        key = (config.decay_px, config.centre_holes, config.planes)
        if key not in self._closings:
            d, c = self.centre.disparity, self.centre.confidence  # outside the timer: the stereo has its own
            parts = self._street_parts_for(config.planes)
            rows = None
            if config.centre_holes in ("background_column", "learned"):  # both start from the rows' closing
                by_rows = self._closed(replace(config, centre_holes="background"))
                rows = (by_rows.disparity, by_rows.confidence)
            *closed, selected = self._timed("completion", lambda: close_centre_holes(
                self.req.wide, d, c, self.rig, config, parts, self.p.hole_selector, rows))
            if selected and self.p.hole_selector.tag not in self.models_used:  # a fitted model ran: say so
                self.models_used.append(self.p.hole_selector.tag)
            self._closings[key] = MapEstimate(*closed)
        return self._closings[key]

    def _street_parts_for(self, planes) -> tuple[np.ndarray | None, np.ndarray | None]:
        """:attr:`street_parts` for other plane settings than the pipeline's (a search over them)."""
        if planes == self.p.surround.planes:
            return self.street_parts
        if planes not in self._other_parts:
            centre = self.centre
            self._other_parts[planes] = self._timed("completion", lambda: street_parts(
                centre.disparity, centre.confidence, self.rig, planes))
        return self._other_parts[planes]

    @cached_property
    def street_parts(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The centre's ground plane and street sides for the pipeline's completion settings
        (:func:`street_parts`), computed once for the street test, the decision modes' hidden strip and the
        completion."""
        centre = self.centre  # outside the timer: it runs the stereo, which has its own
        return self._timed("completion", lambda: street_parts(centre.disparity, centre.confidence, self.rig,
                                                              self.p.surround.planes))

    @cached_property
    def side(self) -> MapEstimate:
        return self._mt[1]

    @cached_property
    def completion(self) -> MapEstimate:
        """The classical completion of the centre over the whole wide FOV."""
        return self._complete(self.p.surround)

    def _complete(self, config: CompletionConfig) -> MapEstimate:
        """:func:`complete_surround` of the centre with ``config``, reusing what this request computed
        already: the street parts of its plane settings and the FOV's holes closed as it closes them
        (:meth:`_closed`, shared with the decision modes)."""
        centre = self.centre  # each stage's timer holds its own work only
        street = self._street_parts_for(config.planes)
        closed = None
        if config.centre_holes != "method" and not self.learned:
            holes = self._closed(config)
            closed = (holes.disparity, holes.confidence)
        disp, conf = self._timed("completion", lambda: complete_surround(
            self.req.wide, centre.disparity, centre.confidence, self.rig, config, street=street, closed=closed))
        return MapEstimate(disp, conf)

    def completion_for(self, pred) -> MapEstimate:
        """The classical completion with the settings a model was trained with (its manifest's
        ``prior_completion``), or the pipeline's own when it records none."""
        return self.completion_with(self.p.prior_completion(pred))

    def completion_with(self, config: CompletionConfig) -> MapEstimate:
        """The classical completion with other settings than the pipeline's (memoised per settings)."""
        if config == self.p.surround:
            return self.completion
        key = repr(config)
        if key not in self._other_completions:
            self._other_completions[key] = self._complete(config)
        return self._other_completions[key]

    @property
    def rgbd(self) -> MapEstimate:
        return self.rgbd_of(RGBD_SIDENET)

    def rgbd_of(self, name: str) -> MapEstimate:
        """An RGBD-SHG-SIDENet's estimate (the street one, or the all-kinds one), memoised per model."""
        if name not in self._rgbd:
            pred = self._model(name)
            sparse, valid = sample_sparse(self.centre.disparity, self.rig)
            prior = self.completion_for(pred).disparity if pred.manifest.config.get("prior_channel") else None
            self._rgbd[name] = self._timed(name, lambda: pred.side_net(self.req.wide, sparse, valid, prior,
                                                                       self.scale))
        return self._rgbd[name]

    @cached_property
    def shg(self) -> MapEstimate:
        """SHG-Fusion of rgbd with a stereo map that has values everywhere: the learned stereo branch, or
        the classical completion of SGBM when the source is classical."""
        pred = self._model(SHG_FUSION)
        dense = self.stereo if self.learned else self.completion_for(pred)
        rgbd = self.rgbd
        return self._timed(SHG_FUSION, lambda: pred.fuse(rgbd.disparity, dense.disparity, self.req.wide,
                                                          self.scale))

    @cached_property
    def scale(self) -> float | None:
        """The scene's measured scale (:func:`measured_scale` of the centre), which anchors the networks."""
        centre = self.centre
        return measured_scale(centre.disparity, centre.confidence, self.rig)

    @cached_property
    def street(self) -> bool:
        """Whether the stereo estimate shows a street scene (:func:`street_scene`; with street sides on, the
        scene whose :attr:`street_parts` hold them)."""
        if self.p.surround.planes.street.enabled:
            return self.street_parts[1] is not None
        centre = self.centre  # outside the timer: it runs the stereo, which has its own
        return self._timed("completion", lambda: street_scene(centre.disparity, centre.confidence, self.rig,
                                                              self.p.surround.planes))

    # -- modes ------------------------------------------------------------------------------------
    def resolved_mode(self, mode: str) -> str:
        """The mode that answers a request for ``mode``: ``auto`` chooses by the scene, any other is itself.
        ``auto`` runs its street mode in a street whose measured scale every network of that mode covers
        (:attr:`covered_by_networks`), else its small-scale mode where the scene measures under
        :data:`AUTO_SMALL_SCALE_PX` and that mode's network is loaded (:attr:`small_scale`), else the
        classical mode."""
        if mode != "auto":
            return mode
        if self.street and self.covered_by_networks(AUTO_STREET_MODE):
            return AUTO_STREET_MODE
        if self.p.availability(AUTO_SMALL_SCALE_MODE, self.req.stereo)[0] and self.small_scale:
            return AUTO_SMALL_SCALE_MODE
        return AUTO_OTHER_MODE

    @property
    def small_scale(self) -> bool:
        """Whether the scene's measured scale, at the all-kinds network's working width (which must be
        loaded), is below :data:`AUTO_SMALL_SCALE_PX` (False when nothing was measured)."""
        if self.scale is None:
            return False
        width = self.p.registry.get(RGBD_ALLKINDS).pre.work_width
        return self.scale * work_scale(self.req.wide.shape[:2], width) < AUTO_SMALL_SCALE_PX

    def covered_by_networks(self, mode: str) -> bool:
        """Whether the scene's measured scale, at each network's working size, is at least the smallest scale
        the network is trusted with (its manifest's ``min_scale_px``): below it, cross-validation found the
        networks lost to the classical completion on every kind (docs/evaluation.md)."""
        floors = [(pred.manifest.preprocessing.min_scale_px, pred) for pred in
                  (self.p.registry.get(name) for name in FUSION_MODES[mode].models(StereoSource(self.req.stereo)))]
        if all(floor is None for floor, _ in floors):
            return True
        scale = self.scale
        return scale is not None and all(
            floor is None or scale * work_scale(self.req.wide.shape[:2], pred.pre.work_width) >= floor
            for floor, pred in floors)

    def mode_output(self, mode: str) -> MapEstimate:
        rig = self.rig
        if mode == "sm":
            return self.stereo
        if mode == "side":
            return self.side
        if mode == "ds":
            return _select(self.decision_centre, self.side, rig, self.stereo_region)
        if mode == "ds_fgs":
            ds = _select(self.decision_centre, self.side, rig, self.stereo_region)
            smooth = self._timed("fgs", lambda: smooth_seam(self.req.wide, ds.disparity, rig, self.p.seam))
            return MapEstimate(smooth, ds.confidence)
        if mode == "prop":
            return _select(self.centre, self.completion, rig, self.stereo_region)
        if mode == "rgbd":
            return self.rgbd
        if mode == "rgbd_ds":
            return _select(self.decision_centre, self.rgbd, rig, self.stereo_region)
        if mode == "anchored_ds":
            return _select(self.decision_centre, self.rgbd_of(RGBD_ALLKINDS), rig, self.stereo_region)
        if mode == "shg":
            return self.shg
        if mode == "full":
            return _select(self.decision_centre, self.shg, rig, self.stereo_region)
        raise InvalidInput(f"unknown mode {mode!r}")
