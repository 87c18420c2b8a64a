"""Samples rendered at full size (``render: full``) reach the network exactly as the service feeds it.

The bug this guards against was measured: a model trained on natively small renders scored 34.6 % D1 on
its validation and 56.9 % through the pipeline, because the pipeline resizes full-size photos and their
classical products, which the training cache never did.
"""


import shutil

import numpy as np
import pytest
import torch

from app.dataclass_io import config_to_dict
from app.fusion.completion import CompletionConfig
from app.fusion.completion.hole_selector import REPO_STORE, SELECTOR_DIR
from app.inference.model_store import Preprocessing, save_model
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.nets.registry import build_network, network_config
from app.synth import make_sample
from app.training.config import DataConfig, TrainConfig
from app.training.prepared import Rendering, check_cache_config, prepare_one, prepare_split
from app.training.tasks import FusionTask
from app.training.trainer import PreparedDataset, _crop

WORK_WIDTH = 192
SEED, FAMILY = 11, "street"


@pytest.fixture(scope="module")
def prepared() -> dict:
    return prepare_one(SEED, FAMILY, (0, 0), 2.0, Rendering("full", WORK_WIDTH))


def test_full_render_is_the_evaluation_scene_on_the_working_grid(prepared):
    full = make_sample(SEED, FAMILY)  # what synth-val/synth-test evaluate: the family's full size
    h = round(full.wide.shape[0] * WORK_WIDTH / full.wide.shape[1])
    assert prepared["wide"].shape == (h, WORK_WIDTH, 3)
    assert tuple(prepared["tele_rect"]) == full.rig.rect_for_size((h, WORK_WIDTH))
    scale = WORK_WIDTH / full.wide.shape[1]
    gt = prepared["disparity"]
    assert np.nanmax(gt) == pytest.approx(np.nanmax(full.disparity) * scale, rel=0.05)
    assert "tele" not in prepared  # only the W-convention tele is trained on


def test_the_rgbd_network_sees_in_training_what_it_sees_in_the_pipeline(tmp_path, prepared):
    cfg = network_config("rgbd-shg-sidenet", "tiny").to_dict()
    cfg.update(sparse_channel=True, validity_channel=True, prior_channel=True, residual=True)
    net = build_network("rgbd-shg-sidenet", cfg)
    save_model(tmp_path, "rgbd-shg-sidenet", "0.0.0-test", net, "rgbd-shg-sidenet", "tiny", cfg,
               Preprocessing(WORK_WIDTH, int(cfg["maxdisp"]), int(cfg["input_multiple"]),
                             prior_completion=config_to_dict(CompletionConfig())))
    # a store as the service's: the networks and the hole selector the prepared completion closed with
    shutil.copytree(REPO_STORE / SELECTOR_DIR, tmp_path / SELECTOR_DIR)
    pipeline = Pipeline(ModelRegistry.load(tmp_path))
    seen = {}
    served = pipeline.registry.get("rgbd-shg-sidenet").net
    served.register_forward_pre_hook(lambda m, args, kwargs: seen.update(image=args[0], **kwargs), with_kwargs=True)
    s = make_sample(SEED, FAMILY)
    pipeline.run(PipelineRequest(s.wide, s.tele, s.rig, "rgbd", "classical"))

    h, w = prepared["wide"].shape[:2]
    image = (seen["image"][0, :, :h, :w].permute(1, 2, 0).numpy() * 255).round()
    assert np.abs(image - prepared["wide"]).max() <= 1
    assert torch.allclose(seen["prior"][0, 0, :h, :w], torch.from_numpy(np.nan_to_num(prepared["completion"])),
                          atol=1e-4)
    # the pipeline's sparse samples are a subset of the prepared SGBM samples, value for value
    sparse, valid = seen["sparse"][0, 0, :h, :w].numpy(), seen["valid"][0, 0, :h, :w].numpy() > 0
    assert valid.sum() > 50
    assert np.allclose(sparse[valid], prepared["sgbm"][valid], atol=1e-5)


def test_batches_pad_like_the_predictor_and_crop_consistently(tmp_path):
    prepare_split(tmp_path, "train", 2, ("street", "indoor"), (0, 0), rendering=Rendering("full", WORK_WIDTH))
    data = PreparedDataset(tmp_path, "train", 2, maxdisp=96, multiple=16)
    street, indoor = data.item(0), data.item(1)
    assert street["disparity"].shape[0] % 16 == 0 and indoor["disparity"].shape[0] > street["disparity"].shape[0]
    # validation measures in pixels of the full-size photo, as the evaluation does
    assert float(street["wide_px"]) == pytest.approx(1242 / WORK_WIDTH)
    raw_h = int(np.load(tmp_path / "train" / "000000.npz")["wide"].shape[0])
    assert not street["valid"][raw_h:].any()  # no ground truth in the padding
    crop = _crop(indoor, (64, WORK_WIDTH), np.random.default_rng(3))
    x0, y0, x1, y1 = crop["tele_rect"].tolist()
    assert crop["tele_mask"].sum() == (x1 - x0) * (y1 - y0) > 0
    assert crop["tele_mask"][y0:y1, x0:x1].all()
    batch = data.batch([0, 1], torch.device("cpu"), (64, WORK_WIDTH), np.random.default_rng(0))
    assert batch["wide"].shape == (2, 3, 64, WORK_WIDTH) and batch["wide_px"].shape == (2,)
    with pytest.raises(ValueError, match="smaller than the training crop"):
        _crop(street, (street["disparity"].shape[0] + 16, WORK_WIDTH), np.random.default_rng(0))
    # the family ablation trains on a cache's other families only
    only_street = PreparedDataset(tmp_path, "train", 2, maxdisp=96, multiple=16, exclude_families=("indoor",))
    assert len(only_street) == 1 and only_street.item(0)["disparity"].shape == street["disparity"].shape
    # a full render is never written into a cache prepared another way
    for other in (Rendering(), Rendering("full", WORK_WIDTH, camera_effects=False)):
        with pytest.raises(ValueError, match="another render"):
            check_cache_config(tmp_path, writing=True, rendering=other)


def test_fusion_task_runs_on_crops_that_cut_the_tele_rect(tmp_path):
    """A training crop of a tall sample may cut the tele rect; the learned path still completes MT's centre."""
    prepare_split(tmp_path, "train", 2, ("indoor",), (0, 0), rendering=Rendering("full", WORK_WIDTH))
    cfg = TrainConfig(name="shg-fusion", architecture="shg-fusion", stereo_source="learned", work_width=WORK_WIDTH,
                      data=DataConfig(cache_dir=str(tmp_path), families=("indoor",), hw=(48, WORK_WIDTH),
                                      render="full"))
    data = PreparedDataset(tmp_path, "train", 2, maxdisp=96, multiple=16)
    batch = data.batch([0, 1], torch.device("cpu"), (48, WORK_WIDTH), np.random.default_rng(1))
    assert (batch["tele_rect"][:, 3] - batch["tele_rect"][:, 1] < 108 * WORK_WIDTH / 384).all()  # cut
    upstream = {"mt-tw-smnet": build_network("mt-tw-smnet", "tiny").eval(),
                "rgbd-shg-sidenet": build_network("rgbd-shg-sidenet", "tiny").eval()}
    out = FusionTask(cfg, build_network("shg-fusion", "tiny"), upstream)(batch, torch.Generator().manual_seed(0))
    assert out.main.disparity.shape == (2, 48, WORK_WIDTH) and torch.isfinite(out.main.disparity).all()


def test_full_render_needs_the_crop_width_to_be_the_working_width():
    with pytest.raises(ValueError, match="working width"):
        TrainConfig(name="x", architecture="rgbd-shg-sidenet", work_width=384,
                    data=DataConfig(hw=(128, 320), render="full"))
    with pytest.raises(ValueError, match="render"):
        TrainConfig(name="x", architecture="rgbd-shg-sidenet", data=DataConfig(render="big"))
