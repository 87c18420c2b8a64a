"""The fusion-mode pipeline with real (tiny, random-weight) networks loaded from a model store."""

import numpy as np
import pytest

from app.errors import InvalidInput, ModelUnavailable
from app.fusion.classical_stereo import stereo_region
from app.geometry import TeleWideRig
from app.inference.modes import (
    AUTO_OTHER_MODE,
    AUTO_SMALL_SCALE_MODE,
    AUTO_STREET_MODE,
    FUSION_MODES,
    MT_TW_SMNET,
    RGBD_ALLKINDS,
    StereoSource,
)
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry


@pytest.fixture(scope="module")
def pipeline(tiny_store):
    return Pipeline(ModelRegistry.load(tiny_store))


@pytest.fixture(scope="module")
def request_of(pair):
    rig = TeleWideRig.centred(pair.wide.shape[:2], tele_hw=pair.tele.shape[:2])
    return lambda mode, stereo: PipelineRequest(pair.wide, pair.tele, rig, mode, StereoSource(stereo))


@pytest.mark.parametrize("stereo", ["learned", "classical"])
@pytest.mark.parametrize("mode", list(FUSION_MODES))
def test_every_mode_gives_a_full_size_map(pipeline, request_of, pair, mode, stereo):
    res = pipeline.run(request_of(mode, stereo))
    H, W = pair.wide.shape[:2]
    assert res.disparity.shape == (H, W) and res.disparity.dtype == np.float32
    assert res.confidence.shape == (H, W) and np.nanmin(res.confidence) >= 0 and np.nanmax(res.confidence) <= 1
    # auto answers with the mode it chose for the scene, and names it
    ran = res.mode if mode == "auto" else mode
    assert res.mode == ran and res.stereo == StereoSource(stereo)
    assert mode != "auto" or ran in (AUTO_STREET_MODE, AUTO_SMALL_SCALE_MODE, AUTO_OTHER_MODE)
    rig = request_of(mode, stereo).rig
    if mode == "sm" and stereo == "classical":
        # SGBM alone: nothing outside the tele FOV and the band right of it that the tele sees
        assert np.isnan(res.disparity[~stereo_region(pipeline.classical, rig)]).all()
    else:
        assert np.isfinite(res.disparity).mean() > 0.95
    expected = set(FUSION_MODES[ran].models(StereoSource(stereo)))
    assert {t.split("@")[0] for t in res.models} == expected


def test_decision_selection_keeps_stereo_inside(pipeline, request_of):
    sm = pipeline.run(request_of("sm", "learned")).disparity
    rig = request_of("sm", "learned").rig
    for mode in ("ds", "rgbd_ds", "full"):
        out = pipeline.run(request_of(mode, "learned")).disparity
        inside = rig.tele_mask()
        np.testing.assert_allclose(out[inside], sm[inside], rtol=0, atol=1e-5)


def test_classical_decision_closes_sgbm_holes_by_row_not_with_the_network(pipeline, request_of):
    """Inside the tele FOV the decision modes answer SGBM where it matched and, in its holes, the nearest
    match of the same row -- the value `prop` gives there -- whatever the surround network says."""
    sm = pipeline.run(request_of("sm", "classical")).disparity
    prop = pipeline.run(request_of("prop", "classical")).disparity
    inside = request_of("sm", "classical").rig.tele_mask()
    holes = inside & ~np.isfinite(sm)
    assert holes.sum() > 50  # the pair's occlusions and the FOV's left strip give SGBM holes to close
    for mode, surround_mode in (("rgbd_ds", "rgbd"), ("full", "shg")):
        out = pipeline.run(request_of(mode, "classical")).disparity
        matched = inside & np.isfinite(sm)
        np.testing.assert_array_equal(out[matched], sm[matched])
        np.testing.assert_allclose(out[holes], prop[holes], rtol=0, atol=1e-6)
        surround_net = pipeline.run(request_of(surround_mode, "classical")).disparity
        assert not np.allclose(out[holes], surround_net[holes], atol=1e-3)


def test_classical_centre_recovers_the_planar_disparity(pipeline, request_of, pair):
    res = pipeline.run(request_of("prop", "classical"))
    rig = request_of("prop", "classical").rig
    inside = res.disparity[rig.tele_mask()]
    good = np.abs(inside - pair.disparity_px) <= 1.0
    assert good.mean() > 0.9
    assert np.isfinite(res.disparity).all()


def test_shared_network_outputs_are_computed_once(pipeline, request_of, monkeypatch):
    pred = pipeline.registry.get(MT_TW_SMNET)
    calls = []
    original = pred.net.forward

    def counting(*args, **kwargs):
        calls.append(kwargs)
        return original(*args, **kwargs)

    monkeypatch.setattr(pred.net, "forward", counting)
    pipeline.run(request_of("ds_fgs", "learned"))   # reads the stereo and the SIDE branch
    assert len(calls) == 1 and calls[0] == {"run_sm": True, "run_side": True}
    calls.clear()
    pipeline.run(request_of("full", "learned"))     # sm feeds rgbd, shg and DS
    assert len(calls) == 1 and calls[0] == {"run_sm": True, "run_side": False}


def test_same_input_same_output(pipeline, request_of):
    a = pipeline.run(request_of("full", "learned")).disparity
    b = pipeline.run(request_of("full", "learned")).disparity
    assert np.array_equal(a, b, equal_nan=True)


def test_missing_model_names_the_model_and_what_works(empty_store, request_of):
    p = Pipeline(ModelRegistry.load(empty_store))
    with pytest.raises(ModelUnavailable, match="mt-tw-smnet") as exc:
        p.run(request_of("ds", "classical"))
    assert "prop (stereo=classical)" in str(exc.value)
    assert p.default_stereo("prop") == StereoSource.classical
    assert p.default_mode() == "prop"  # full needs models an empty store lacks
    assert np.isfinite(p.run(request_of("prop", "classical")).disparity).all()


def test_unknown_mode_is_invalid_input(pipeline, request_of):
    with pytest.raises(InvalidInput, match="choose one of"):
        pipeline.run(request_of("nope", "learned"))


def test_warmup_runs(pipeline):
    pipeline.warmup()


def test_warmup_reaches_every_stage_in_three_runs_and_checks_the_answer(pipeline, empty_store, monkeypatch):
    """Three runs (full with classical stereo, anchored_ds, ds_fgs with learned) reach every stage and every
    loaded network, and a fourth the working grid's resampling; without models, prop alone (and on a
    working grid). A model that answers NaN stops the worker from being ready."""
    from app.errors import ModelIntegrityError

    seen: list[tuple[str, set[str]]] = []
    run = Pipeline.run

    def spy(self, request):
        result = run(self, request)
        seen.append((request.mode, set(result.timings_ms) - {"pipeline"}))
        return result

    monkeypatch.setattr(Pipeline, "run", spy)
    timings = pipeline.warmup()
    assert list(timings) == ["full/classical", "anchored_ds/classical", "ds_fgs/learned",
                             "prop/classical on a working grid"]
    stages = set().union(*(s for _, s in seen))
    assert {"sgbm", "completion", "mt-tw-smnet", "rgbd-shg-sidenet", "rgbd-shg-sidenet-allkinds", "shg-fusion",
            "fgs", "downscale", "upsample"} <= stages
    seen.clear()
    assert list(Pipeline(ModelRegistry.load(empty_store)).warmup()) == ["prop/classical",
                                                                        "prop/classical on a working grid"]

    def nan_answer(self, request):
        result = run(self, request)
        return type(result)(result.disparity * np.nan, result.confidence * np.nan, result.mode, result.stereo,
                            result.models, result.timings_ms)

    monkeypatch.setattr(Pipeline, "run", nan_answer)
    with pytest.raises(ModelIntegrityError, match="non-finite"):
        pipeline.warmup()


def test_a_prior_channel_gets_the_completion_settings_it_was_trained_with(tiny_store, tmp_path, request_of,
                                                                        monkeypatch):
    """A model records the completion settings of its training prior; the pipeline feeds it exactly those,
    even when the service's own `prop` settings differ."""
    import json
    import shutil
    from dataclasses import replace

    import app.inference.pipeline as pl
    from app.dataclass_io import config_to_dict
    from app.fusion.completion import CompletionConfig
    from app.inference.model_store import latest_versions

    store = tmp_path / "store"
    shutil.copytree(tiny_store, store)
    vdir = latest_versions(store)["rgbd-shg-sidenet"]
    m = json.loads((vdir / "manifest.json").read_text())
    assert m["config"]["prior_channel"], "the tiny RGBD profile should read a prior"
    trained_with = replace(CompletionConfig(), method="row")
    m["preprocessing"]["prior_completion"] = config_to_dict(trained_with)
    (vdir / "manifest.json").write_text(json.dumps(m))

    seen = []
    original = pl.complete_surround
    monkeypatch.setattr(pl, "complete_surround", lambda *a, **kw: seen.append(a[4]) or original(*a, **kw))
    pipe = Pipeline(ModelRegistry.load(store))
    pipe.run(request_of("rgbd", "classical"))
    assert seen == [trained_with]
    seen.clear()
    pipe.run(request_of("prop", "classical"))
    assert seen == [CompletionConfig()]


def test_default_mode_is_auto_when_its_models_load(pipeline):
    assert pipeline.default_mode() == "auto"
    assert pipeline.default_mode("sm") == "sm"




def test_auto_answers_a_street_with_full_a_small_scale_with_the_anchored_network_and_the_rest_with_prop(
        pipeline, request_of, street_pair, make_pair, tiny_store, tmp_path):
    import shutil

    wide, tele, rig = street_pair
    street = pipeline.run(PipelineRequest(wide, tele, rig, "auto", StereoSource.classical))
    full = pipeline.run(PipelineRequest(wide, tele, rig, "full", StereoSource.classical))
    assert street.mode == "full" and street.models == full.models
    np.testing.assert_array_equal(street.disparity, full.disparity)
    # the shared test pair: no ground reaching a horizon, 3 px over a 256-px width: 1.9 px at the networks'
    # working width of 160, under AUTO_SMALL_SCALE_PX
    small = pipeline.run(request_of("auto", "classical"))
    anchored = pipeline.run(request_of("anchored_ds", "classical"))
    assert small.mode == "anchored_ds" and [m.split("@")[0] for m in small.models] == [RGBD_ALLKINDS]
    np.testing.assert_array_equal(small.disparity, anchored.disparity)
    # the same kind of scene at 12 px (7.5 working px): prop, no network
    near = make_pair(disparity_px=12)
    near_rig = TeleWideRig.centred(near.wide.shape[:2], tele_hw=near.tele.shape[:2])
    other = pipeline.run(PipelineRequest(near.wide, near.tele, near_rig, "auto", StereoSource.classical))
    prop = pipeline.run(PipelineRequest(near.wide, near.tele, near_rig, "prop", StereoSource.classical))
    assert other.mode == "prop" and other.models == ()
    np.testing.assert_array_equal(other.disparity, prop.disparity)
    # a store without the all-kinds network answers the small scene with prop
    store = tmp_path / "street-only"
    shutil.copytree(tiny_store, store)
    shutil.rmtree(store / RGBD_ALLKINDS)
    without = Pipeline(ModelRegistry.load(store)).run(request_of("auto", "classical"))
    assert without.mode == "prop" and without.models == ()


@pytest.mark.parametrize("mode", ["auto", "full", "shg", "prop"])
def test_stage_timings_do_not_count_one_stage_inside_another(pipeline, mode, street_pair):
    """Each stage's timer holds its own work: a stage that first needs another (the street test needs SGBM,
    SHG-Fusion needs RGBD) must not time that one too, so the stages add up to at most the whole run."""
    wide, tele, rig = street_pair
    result = pipeline.run(PipelineRequest(wide, tele, rig, mode, StereoSource.classical))
    stages = {k: v for k, v in result.timings_ms.items() if k != "pipeline"}
    assert "sgbm" in stages and "completion" in stages
    assert sum(stages.values()) <= result.timings_ms["pipeline"] * 1.001


def _store_with_floor(tiny_store, tmp_path, floor: float):
    """A copy of the tiny store whose disparity-fed networks trust only scenes of at least ``floor``, without
    the all-kinds network (so a scene below the floor is answered by prop whatever its scale)."""
    import json
    import shutil

    store = tmp_path / f"floor-{floor:g}"
    shutil.copytree(tiny_store, store)
    shutil.rmtree(store / RGBD_ALLKINDS)
    for manifest in store.glob("*/*/manifest.json"):
        m = json.loads(manifest.read_text())
        if m["name"] != MT_TW_SMNET:
            m["preprocessing"]["min_scale_px"] = floor
            manifest.write_text(json.dumps(m))
    return store


def test_auto_answers_a_street_below_the_networks_scale_floor_with_prop(tiny_store, tmp_path, street_pair):
    """The networks are trusted only at the disparity scales they were trained on (their manifest's
    min_scale_px, working px): a street measured below it is answered by prop, one above it by full."""
    from app.fusion.scale import measured_scale
    from app.geometry.work_grid import work_scale

    wide, tele, rig = street_pair
    low = Pipeline(ModelRegistry.load(_store_with_floor(tiny_store, tmp_path, 1000.0)))
    centre = low.run(PipelineRequest(wide, tele, rig, "sm", StereoSource.classical))
    scale = measured_scale(centre.disparity, centre.confidence, rig) * work_scale(wide.shape[:2], 160)
    assert 0.5 < scale < 1000.0
    below = low.run(PipelineRequest(wide, tele, rig, "auto", StereoSource.classical))
    # no network ran; in a street the hole selector closes the FOV's holes, and the answer names it
    assert below.mode == "prop" and below.models == (low.hole_selector.tag,)
    high = Pipeline(ModelRegistry.load(_store_with_floor(tiny_store, tmp_path, scale * 0.9)))
    assert high.run(PipelineRequest(wide, tele, rig, "auto", StereoSource.classical)).mode == "full"
    at = Pipeline(ModelRegistry.load(_store_with_floor(tiny_store, tmp_path, scale * 1.1)))
    assert at.run(PipelineRequest(wide, tele, rig, "auto", StereoSource.classical)).mode == "prop"


def test_run_modes_answers_several_modes_from_one_run_as_single_runs_do(pipeline, request_of):
    modes = ["prop", "full", "auto", "side"]
    together = pipeline.run_modes(request_of("prop", "classical"), modes)
    for mode in modes:
        alone = pipeline.run(request_of(mode, "classical"))
        assert together[mode].mode == alone.mode
        np.testing.assert_array_equal(together[mode].disparity, alone.disparity)
