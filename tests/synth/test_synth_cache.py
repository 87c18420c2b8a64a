"""The on-disk cache of synthetic samples round-trips exactly and refuses to mix parameters."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.synth import make_sample, read_cached, split_seeds, write_cache
from app.synth.cache import MANIFEST, cached_files

HW = (64, 200)


def test_write_cache_then_read_cached_gives_the_generated_samples(tmp_path):
    folder = write_cache(tmp_path, "val", 3, ("street", "layers"), HW, 2.0, progress=False)
    manifest = json.loads((folder / MANIFEST).read_text())
    assert manifest["complete"] and manifest["n"] == 3 and manifest["hw"] == list(HW)
    files = cached_files(folder)
    assert [f.name for f in files] == [f"{i:06d}-{fam}-{seed}.npz" for i, (fam, seed) in
                                      enumerate(zip(["street", "layers", "street"], split_seeds("val", 3)))]
    for path, seed, fam in zip(files, split_seeds("val", 3), ["street", "layers", "street"]):
        got, want = read_cached(path), make_sample(seed, fam, HW)
        for field in ("wide", "tele", "disparity", "occlusion"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
        assert got.rig == want.rig and got.name == want.name and got.meta == want.meta


def test_a_cache_written_with_other_parameters_is_refused(tmp_path):
    write_cache(tmp_path, "test", 1, ("indoor",), HW, 2.0, progress=False)
    with pytest.raises(ValueError, match="other parameters"):
        write_cache(tmp_path, "test", 1, ("indoor",), (64, 160), 2.0, progress=False)
    with pytest.raises(ValueError, match="unknown family"):
        write_cache(tmp_path, "train", 1, ("forest",), HW, 2.0, progress=False)
