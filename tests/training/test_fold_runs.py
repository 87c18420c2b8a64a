"""Cross-validation of a training recipe: each fold's run trains outside its fold, validates on it, borrows the
prepared samples instead of computing them again, and exports the weights of its last step."""

import json
import os
from dataclasses import replace
from pathlib import Path

import pytest

from app.evaluation.cross_validation import assign_folds
from app.inference.registry import ModelRegistry
from app.training.config import DataConfig, TrainConfig
from app.training.fold_runs import fold_config, fold_report, read_fold_curves
from app.training.prepared import prepare_data, sample_path
from app.training.realstereo import fold_split, read_scene_table
from app.training.trainer import train


def _recipe(tmp: Path, root: Path) -> TrainConfig:
    data = DataConfig(source="realstereo", root=str(root), cache_dir=str(tmp / "prepared_real"), hw=(32, 128),
                      render="full")
    return TrainConfig(name="rgbd-shg-sidenet", architecture="rgbd-shg-sidenet", profile="tiny",
                       overrides={"sparse_channel": True, "validity_channel": True, "prior_channel": True},
                       run_dir=str(tmp / "cv"), store=str(tmp / "unused_store"), steps=2, batch_size=2, lr=1e-3,
                       warmup_steps=1, val_every=1, log_every=1, threads=1, device="cpu", work_width=128,
                       sparse_source="sgbm", validate_as="decision", data=data)


def test_a_fold_split_holds_out_the_scorers_fold_of_every_kind(fake_realstereo):
    scenes = read_scene_table(fake_realstereo)
    fold_of = assign_folds(scenes)
    for fold in range(3):  # three KITTI frames: three folds; two rooms: two
        split = fold_split(fake_realstereo, fold)
        assert set(split["val"]) == {s.name for s in scenes if fold_of[f"{s.kind}/{s.group}"] == fold}
        assert set(split["train"]) | set(split["val"]) == {s.name for s in scenes}
        assert not set(split["train"]) & set(split["val"])
    first = fold_split(fake_realstereo, 0)
    kept = fold_split(fake_realstereo, 0, keep_in_train=first["val"][:1])
    assert first["val"][0] in kept["train"] and first["val"][0] not in kept["val"]
    with pytest.raises(ValueError, match="holds no scene"):
        fold_split(fake_realstereo, 3)


def test_a_fold_run_trains_outside_its_fold_on_borrowed_samples_and_exports_its_last_step(tmp_path, fake_realstereo):
    recipe = _recipe(tmp_path, fake_realstereo)
    prepare_data(recipe)  # the recipe's cache, prepared once
    runs = {}
    for fold in (0, 1):
        cfg = fold_config(recipe, fold)
        train(cfg)
        runs[fold] = cfg
    cfg = runs[0]
    split = json.loads(Path(cfg.data.split_file).read_text())
    assert split == fold_split(fake_realstereo, 0)
    # every sample of the fold's cache is the recipe cache's file, linked, not computed again
    lent = {os.stat(p).st_ino for p in Path(recipe.data.cache_dir).glob("*/*.npz")}
    fold_files = list(Path(cfg.data.cache_dir).glob("*/*.npz"))
    assert len(fold_files) == 5 and {os.stat(p).st_ino for p in fold_files} <= lent
    assert sample_path(Path(cfg.data.cache_dir), "val", len(split["val"]) - 1).exists()
    # validated on the held-out fold at every step; the export is the last step's, whatever scored best
    curves = read_fold_curves(recipe.run_dir)
    assert sorted(curves) == [0, 1] and sorted(curves[0]) == [1, 2]
    assert {"val_d1_kitti", "val_d1_completion_kitti"} <= set(curves[0][2])
    manifest = ModelRegistry.load(Path(cfg.store)).get("rgbd-shg-sidenet").manifest
    assert manifest.training["steps"] == 2
    assert set(manifest.training["scenes"]) == set(split["train"])
    assert set(manifest.training["validation_scenes"]) == set(split["val"])
    report = fold_report(recipe.run_dir)
    assert "classical completion" in report and "network at step 2" in report
    assert "chosen per fold: fold 0: step" in report and "fold 1: step" in report


def test_a_cache_of_other_settings_does_not_lend_its_samples(tmp_path, fake_realstereo):
    recipe = _recipe(tmp_path, fake_realstereo)
    prepare_data(recipe)
    cfg = fold_config(recipe, 0)
    own = Path(cfg.data.cache_dir)
    own.mkdir(parents=True)
    settings = json.loads((Path(recipe.data.cache_dir) / "config.json").read_text())
    settings["sgbm"]["block_size"] += 2
    (own / "config.json").write_text(json.dumps(settings))
    with pytest.raises(ValueError, match="other settings"):
        prepare_data(cfg)
    with pytest.raises(ValueError, match="--cv-fold"):
        fold_config(recipe, 9)
    with pytest.raises(ValueError, match="realstereo"):
        fold_config(replace(recipe, data=DataConfig()), 0)
