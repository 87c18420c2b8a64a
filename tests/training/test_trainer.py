"""The trainer on a tiny prepared cache: it trains, exports a loadable model, and resumes exactly."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from app.inference.model_store import latest_versions
from app.inference.registry import ModelRegistry
from app.nets.registry import build_network
from app.training.config import DataConfig, LossConfig, TrainConfig, load_train_config
from app.training.prepared import prepare_split
from app.training.tasks import FusionTask
from app.training.trainer import PreparedDataset, batch_indices, lr_at, train

DATA = DataConfig(cache_dir="", families=("street", "indoor"), hw=(64, 128), n_train=4, n_val=2)


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("prepared")


def _cfg(tmp: Path, cache: Path, arch: str, run: str, steps: int, **kw) -> TrainConfig:
    return TrainConfig(name=arch, architecture=arch, profile="tiny", run_dir=str(tmp / run), store=str(tmp / "store"),
                       steps=steps, batch_size=2, lr=1e-3, warmup_steps=1, val_every=2, log_every=1, threads=1,
                       device="cpu", work_width=128, data=replace(DATA, cache_dir=str(cache)), **kw)


@pytest.mark.parametrize("arch,extra", [
    ("mt-tw-smnet", {}),
    ("rgbd-shg-sidenet", {"overrides": {"sparse_channel": True, "validity_channel": True, "prior_channel": True,
                                         "residual": True}, "loss": LossConfig(kind="huber_d1")}),
])
def test_training_exports_a_model_the_registry_serves(tmp_path, cache, arch, extra):
    cfg = _cfg(tmp_path, cache, arch, "run", steps=4, **extra)
    train(cfg)
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert log[0].startswith("step,loss") and len(log) >= 5
    reg = ModelRegistry.load(tmp_path / "store")
    card = reg.card(arch)
    assert card.loaded and "val_d1" in card.metrics and 0 <= card.metrics["val_d1"] <= 1
    assert reg.get(arch).manifest.training["steps"] in (2, 4)


def test_resume_is_exact(tmp_path, cache):
    arch = "rgbd-shg-sidenet"
    straight = _cfg(tmp_path, cache, arch, "straight", steps=4)
    train(straight)
    first = _cfg(tmp_path, cache, arch, "split", steps=4)
    train(first, max_minutes=0.0)        # stops (with a checkpoint) after the first step
    assert torch.load(Path(first.run_dir) / "last.pt", weights_only=True)["step"] == 1
    train(first, resume=True)
    a = torch.load(Path(straight.run_dir) / "last.pt", weights_only=True)["model"]
    b = torch.load(Path(first.run_dir) / "last.pt", weights_only=True)["model"]
    for k in a:
        assert torch.allclose(a[k].float(), b[k].float(), atol=1e-6), k


def test_fusion_trains_on_frozen_upstream_models(tmp_path, cache):
    for arch in ("mt-tw-smnet", "rgbd-shg-sidenet"):
        train(_cfg(tmp_path, cache, arch, f"up-{arch}", steps=2,
                   **({"overrides": {"sparse_channel": True, "validity_channel": True}} if arch != "mt-tw-smnet" else {})))
    cfg = _cfg(tmp_path, cache, "shg-fusion", "fusion", steps=2,
               upstream={"mt-tw-smnet": "mt-tw-smnet", "rgbd-shg-sidenet": "rgbd-shg-sidenet"})
    train(cfg)
    assert "shg-fusion" in latest_versions(tmp_path / "store")
    weights = load_file(str(latest_versions(tmp_path / "store")["shg-fusion"] / "model.safetensors"))
    assert all(torch.isfinite(v).all() for v in weights.values())
    # the classical variant needs only the RGBD model upstream
    train(_cfg(tmp_path, cache, "shg-fusion", "fusion-classical", steps=2, stereo_source="classical",
               upstream={"rgbd-shg-sidenet": "rgbd-shg-sidenet"}))
    # 'mixed' serves both sources: the classical completion is recorded for the stereo=classical path
    train(_cfg(tmp_path, cache, "shg-fusion", "fusion-mixed", steps=4, stereo_source="mixed",
               upstream={"mt-tw-smnet": "mt-tw-smnet", "rgbd-shg-sidenet": "rgbd-shg-sidenet"}))
    assert latest_versions(tmp_path / "store")["shg-fusion"].exists()


def test_fusion_task_feeds_rgbd_the_completion_of_the_learned_centre(tmp_path, cache):
    """With stereo=learned the pipeline gives RGBD-SHG-SIDENet the classical completion of MT-TW-SMNet's
    centre as its prior; training must do the same, not reuse SGBM's completion from the cache."""
    cfg = _cfg(tmp_path, cache, "shg-fusion", "probe", steps=1, stereo_source="learned")
    d = cfg.data
    prepare_split(Path(d.cache_dir), "train", d.n_train, d.families, d.hw, d.zoom)
    rgbd = build_network("rgbd-shg-sidenet", "tiny")
    assert rgbd.cfg.prior_channel
    seen = {}

    def spy(image, sparse=None, valid=None, prior=None):
        seen["prior"] = prior
        return rgbd(image, sparse, valid, prior)

    spy.cfg = rgbd.cfg
    mt = build_network("mt-tw-smnet", "tiny").eval()
    task = FusionTask(cfg, build_network("shg-fusion", "tiny"), {"mt-tw-smnet": mt, "rgbd-shg-sidenet": spy})
    data = PreparedDataset(Path(cfg.data.cache_dir), "train", cfg.data.n_train, 16)
    batch = data.batch(np.arange(2), torch.device("cpu"))
    task(batch, torch.Generator().manual_seed(0))
    prior = seen["prior"][:, 0]
    assert prior.shape == batch["completion"].shape and torch.isfinite(prior).all()
    assert not torch.allclose(prior, batch["completion"])
    # inside the tele FOV the completion keeps the centre: MT-TW-SMNet's own estimate
    with torch.no_grad():
        sm = mt(batch["wide"], batch["tele_w"], run_sm=True, run_side=False).sm.disparity
    tele = batch["tele_mask"]
    assert torch.allclose(prior[tele], sm[tele], atol=1e-4)


def test_data_order_and_schedule_are_functions_of_the_step():
    a = batch_indices(0, 7, 4, 10)
    assert list(a) == list(batch_indices(0, 7, 4, 10)) and len(a) == 4
    epoch0 = set(batch_indices(0, 0, 4, 8)) | set(batch_indices(0, 1, 4, 8))
    assert epoch0 == set(range(8))
    cfg = TrainConfig(name="x", architecture="shg-fusion", steps=100, warmup_steps=10, lr=1.0)
    assert lr_at(cfg, 0) == pytest.approx(0.1) and lr_at(cfg, 10) == pytest.approx(1.0)
    assert lr_at(cfg, 99) == pytest.approx(0.05, abs=0.01)


def test_shipped_configs_load():
    paths = list(Path(__file__).resolve().parents[2].glob("configs/train/**/*.yaml"))
    assert any("ablation" in str(p) for p in paths)
    for path in paths:
        cfg = load_train_config(path)
        assert cfg.architecture in ("mt-tw-smnet", "rgbd-shg-sidenet", "shg-fusion")


def test_unknown_choices_are_refused():
    with pytest.raises(ValueError, match="init"):
        TrainConfig(name="x", architecture="rgbd-shg-sidenet", init="imagenet21k")
    with pytest.raises(ValueError, match="stereo_source"):
        TrainConfig(name="x", architecture="shg-fusion", stereo_source="both")


def test_unknown_config_keys_are_refused(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("name: a\narchitecture: shg-fusion\nstepz: 3\n")
    with pytest.raises(ValueError, match="stepz"):
        load_train_config(p)


def _real_cfg(tmp: Path, root: Path, steps: int = 4, **data) -> TrainConfig:
    real = DataConfig(source="realstereo", root=str(root), cache_dir=str(tmp / "prepared_real"), hw=(32, 128),
                      render="full", **data)
    return TrainConfig(name="rgbd-shg-sidenet", architecture="rgbd-shg-sidenet", profile="tiny",
                       overrides={"sparse_channel": True, "validity_channel": True, "prior_channel": True},
                       run_dir=str(tmp / "run"), store=str(tmp / "store"), steps=steps, batch_size=2, lr=1e-3,
                       warmup_steps=1, val_every=2, log_every=1, threads=1, device="cpu", work_width=128,
                       sparse_source="sgbm", data=real)


def test_training_on_real_pairs_selects_by_kind(tmp_path, fake_realstereo):
    """A real-data run prepares the fixed splits as the service sees them and validates per kind."""
    cfg = _real_cfg(tmp_path, fake_realstereo, kind_repeat={"middlebury": 3}, gray_prob=1.0)
    train(cfg)
    (vdir,) = latest_versions(tmp_path / "store").values()
    manifest = ModelRegistry.load(tmp_path / "store").get("rgbd-shg-sidenet").manifest
    assert "real stereo pairs" in manifest.training["data"] and "val split" in manifest.training["data"]
    assert {"val_d1_kitti", "val_d1_middlebury"} <= set(manifest.metrics)
    assert manifest.preprocessing.prior_completion is not None
    data = PreparedDataset(Path(cfg.data.cache_dir), "train", 3, maxdisp=64, multiple=16,
                           kind_repeat={"middlebury": 3}, gray_prob=1.0)
    assert sorted(data.kinds) == ["kitti", "kitti", "middlebury", "middlebury", "middlebury"]
    room = data.kinds.index("middlebury")
    colour = data.item(room)["wide"]
    assert not torch.equal(colour[0], colour[2])  # the room is stored in colour ...
    wide = data.batch([room], torch.device("cpu"), (32, 128), np.random.default_rng(0))["wide"][0]
    assert torch.equal(wide[0], wide[1]) and torch.equal(wide[1], wide[2])  # ... and trained grey
    # the width the errors are scaled by is the full-size photo's, not the tele crop's
    assert float(data.item(0)["wide_px"]) == pytest.approx(256 / 128)


def test_a_run_for_one_kind_selects_on_it_and_records_only_the_scenes_it_saw(tmp_path, fake_realstereo, capsys):
    """kind_repeat 0 leaves a kind out of training; select_on chooses the export by one kind's D1."""
    import re

    cfg = replace(_real_cfg(tmp_path, fake_realstereo, steps=6, kind_repeat={"middlebury": 0}), select_on="kitti")
    train(cfg)
    manifest = ModelRegistry.load(tmp_path / "store").get("rgbd-shg-sidenet").manifest
    kitti = {int(step): float(d1) for step, d1 in
             re.findall(r"step (\d+): .*?val_d1_kitti ([0-9.]+)", capsys.readouterr().out)}
    assert len(kitti) == 3 and manifest.training["steps"] == min(kitti, key=kitti.get)
    assert manifest.training["scenes"] and all(s.startswith("kitti") for s in manifest.training["scenes"])
    assert any(s.startswith("middlebury") for s in manifest.training["validation_scenes"])
    assert "non-commercial" in manifest.licence  # the fine-tuned start may have seen every kind
    with pytest.raises(ValueError, match="select_on"):
        train(replace(cfg, select_on="forest", run_dir=str(tmp_path / "run2"), store=str(tmp_path / "store2")))


def test_mirror_and_jitter_augment_real_crops_consistently(tmp_path, fake_realstereo):
    """A mirrored crop mirrors every map and the tele rect with it; the jitter changes the image only."""
    cfg = _real_cfg(tmp_path, fake_realstereo, steps=1)
    train(cfg)  # prepares the cache
    plain = PreparedDataset(Path(cfg.data.cache_dir), "train", 3, maxdisp=64, multiple=16)
    mirrored = PreparedDataset(Path(cfg.data.cache_dir), "train", 3, maxdisp=64, multiple=16, flip_prob=1.0)
    jittered = PreparedDataset(Path(cfg.data.cache_dir), "train", 3, maxdisp=64, multiple=16, jitter=0.3)
    cpu = torch.device("cpu")
    a = plain.batch([0], cpu, (32, 128), np.random.default_rng(1))
    b = mirrored.batch([0], cpu, (32, 128), np.random.default_rng(1))  # the same window, then mirrored
    for key in ("wide", "disparity", "valid", "sgbm", "completion", "tele_mask"):
        assert torch.equal(b[key], a[key].flip(-1)), key
    x0, y0, x1, y1 = a["tele_rect"][0].tolist()
    assert b["tele_rect"][0].tolist() == [128 - x1, y0, 128 - x0, y1]
    mask = torch.zeros(32, 128, dtype=torch.bool)
    bx0, by0, bx1, by1 = b["tele_rect"][0].tolist()
    mask[by0:by1, bx0:bx1] = True
    assert torch.equal(mask, b["tele_mask"][0])  # the rect still outlines the mask
    c = jittered.batch([0], cpu, (32, 128), np.random.default_rng(1))
    assert not torch.allclose(c["wide"], a["wide"]) and float(c["wide"].min()) >= 0 and float(c["wide"].max()) <= 1
    for key in ("disparity", "sgbm", "completion"):
        assert torch.equal(c[key], a[key]), key
    with pytest.raises(ValueError, match="MT-TW-SMNet"):
        replace(cfg, architecture="mt-tw-smnet", data=replace(cfg.data, flip_prob=0.5))


def test_fine_tuning_starts_from_the_stored_weights(tmp_path, fake_realstereo):
    first = _real_cfg(tmp_path / "a", fake_realstereo, steps=2)
    train(first)
    (vdir,) = latest_versions(Path(first.store)).values()
    tuned = replace(_real_cfg(tmp_path / "b", fake_realstereo, steps=1), init_from=str(vdir), lr=0.0)
    train(tuned)
    (tuned_dir,) = latest_versions(Path(tuned.store)).values()
    before, after = load_file(vdir / "model.safetensors"), load_file(tuned_dir / "model.safetensors")
    assert before.keys() == after.keys()
    # with lr 0 only batch-norm statistics move: every learned weight is the stored model's
    learned = [k for k in before if "running_" not in k and "num_batches" not in k]
    assert learned and all(torch.equal(before[k], after[k]) for k in learned)
    fresh = build_network("rgbd-shg-sidenet", dict(tuned.overrides, **_tiny_rgbd_config()))
    assert not all(torch.equal(fresh.state_dict()[k], after[k]) for k in learned)


def test_frozen_parameters_and_their_batchnorm_statistics_keep_the_stored_weights(tmp_path, fake_realstereo):
    first = _real_cfg(tmp_path / "a", fake_realstereo, steps=2)
    train(first)
    (vdir,) = latest_versions(Path(first.store)).values()
    tuned = replace(_real_cfg(tmp_path / "b", fake_realstereo, steps=2), init_from=str(vdir), lr=1e-2,
                    freeze=("features.",))
    train(tuned)
    # the last step's weights (the export is the best checkpoint, which may be the start)
    before = load_file(vdir / "model.safetensors")
    after = torch.load(Path(tuned.run_dir) / "last.pt", weights_only=True)["model"]
    frozen = [k for k in before if k.startswith("features.") and "num_batches" not in k]
    trained = [k for k in before if not k.startswith("features.") and "running_" not in k]
    assert frozen and any("running_mean" in k for k in frozen)
    assert all(torch.equal(before[k], after[k]) for k in frozen)
    assert any(not torch.equal(before[k], after[k]) for k in trained)
    with pytest.raises(ValueError, match="no parameter"):
        train(replace(tuned, run_dir=str(tmp_path / "c"), freeze=("encoder.typo",)))


def _tiny_rgbd_config() -> dict:
    from app.nets.registry import network_config

    return network_config("rgbd-shg-sidenet", "tiny").to_dict()


def test_real_training_records_its_scenes_and_inherits_kittis_licence(tmp_path, fake_realstereo):
    cfg = _real_cfg(tmp_path, fake_realstereo, steps=2)
    train(cfg)
    manifest = ModelRegistry.load(tmp_path / "store").get("rgbd-shg-sidenet").manifest
    assert len(manifest.training["scenes"]) == 3 and "middlebury2003_teddy" in manifest.training["scenes"]
    assert manifest.training["validation_scenes"][-1] == "middlebury2003_cones"
    assert manifest.licence.startswith("CC BY-NC-SA 3.0") and "Middlebury" in manifest.licence
    card = (next(iter(latest_versions(tmp_path / "store").values())) / "MODEL_CARD.md").read_text()
    assert "non-commercial" in card and "middlebury2003_teddy" in card


def test_an_anchored_rgbd_step_answers_a_batch_scaled_by_k_with_its_output_scaled_by_k(tmp_path, cache):
    """scale_reference_px: the disparity inputs of each sample are divided by its measured scale (over the
    reference) and the output multiplied back, so the same scene at scale x k is the same problem; the
    export records the reference for the pipeline."""
    from app.nets.registry import build_network, network_config
    from app.training.tasks import SideTask
    from app.training.trainer import PreparedDataset

    overrides = {"sparse_channel": True, "validity_channel": True, "prior_channel": True, "residual": True}
    cfg = _cfg(tmp_path, cache, "rgbd-shg-sidenet", "anchored", steps=2, scale_reference_px=6.0,
               overrides=overrides)
    config = {**network_config("rgbd-shg-sidenet", "tiny").to_dict(), **overrides}
    torch.manual_seed(0)
    net = build_network("rgbd-shg-sidenet", config).eval()
    train(cfg)  # prepares the cache and exports the model
    data = PreparedDataset(Path(cfg.data.cache_dir), "train", 2, int(config["maxdisp"]), int(config["input_multiple"]))
    batch = data.batch([0, 1], torch.device("cpu"))
    task = SideTask(cfg, net)
    with torch.no_grad():
        base = task(batch, torch.Generator().manual_seed(1)).main.disparity
        for k in (0.1, 5.0):
            scaled = dict(batch, sgbm=batch["sgbm"] * k, completion=batch["completion"] * k)
            out = task(scaled, torch.Generator().manual_seed(1)).main.disparity
            # float32 rounding, relative to the largest disparity of the batch
            torch.testing.assert_close(out, base * k, rtol=1e-3, atol=1e-4 * k * float(base.abs().max()))
    assert ModelRegistry.load(tmp_path / "store").get("rgbd-shg-sidenet").manifest.preprocessing.scale_reference_px == 6.0
    with pytest.raises(ValueError, match="scale_reference_px"):
        _cfg(tmp_path, cache, "mt-tw-smnet", "bad", steps=1, scale_reference_px=6.0)
