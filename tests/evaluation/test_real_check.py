"""The real-photo visual check: disjoint halves, the photo itself as the wide view, a contact sheet with one
row per photo and one disparity picture per available mode."""

from __future__ import annotations

import cv2
import numpy as np

from app.evaluation.real_check import SPLITS, check_photos, check_sample, write_check
from app.inference.pipeline import Pipeline
from app.inference.registry import ModelRegistry
from app.synth.textures import load_scene_photo


def test_halves_are_disjoint_and_stable():
    photos = check_photos(wallpapers=False)
    dev = {p.key for p in photos if p.split == "dev"}
    held = {p.key for p in photos if p.split == "held-out"}
    assert dev and held and not dev & held
    assert photos == check_photos(wallpapers=False)


def test_the_wide_view_is_the_photo():
    photo = check_photos(wallpapers=False)[0]
    sample = check_sample(photo)
    assert sample.meta["photo"] == photo.key
    assert sample.tele.shape == sample.wide.shape
    # the wide image is a crop of the photo (plus sensor noise): its colours are the photo's
    src = load_scene_photo(photo.key).reshape(-1, 3).astype(np.float32).mean(0)
    assert np.abs(sample.wide.reshape(-1, 3).astype(np.float32).mean(0) - src).max() < 40
    # and the layered geometry gives the centre real parallax for stereo to find
    assert np.nanmax(sample.disparity[sample.rig.tele_mask()]) > 5


def test_contact_sheet_has_a_row_per_photo(tmp_path):
    out = tmp_path / "check.png"
    pipeline = Pipeline(ModelRegistry.load(tmp_path / "empty-store"))  # no models: prop/classical only
    keys = write_check(pipeline, out, "held-out", width=960, wallpapers=False)
    sheet = cv2.imread(str(out))
    assert keys == [p.key for p in check_photos(wallpapers=False) if p.split == "held-out"]
    # each row is wide | prop at 360x960 each, scaled to 960 wide: 180 px per row
    assert sheet.shape[1] == 960 and sheet.shape[0] == 180 * len(keys)
    assert set(SPLITS) == {"dev", "held-out"}
