"""Sparse sampling hits the paper's 20 % / 12 % rates on valid pixels and is deterministic."""

import numpy as np
import pytest

from app.fusion.sparse import SparseConfig, sample_sparse, sample_sparse_random
from app.geometry import TeleWideRig

RIG = TeleWideRig.centred((90, 160), 2.0)


def _disparity(hole_fraction=0.3, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(1, 50, RIG.wide_hw).astype(np.float32)
    d[rng.random(RIG.wide_hw) < hole_fraction] = np.nan
    return d


def _rates(d, mask):
    valid = np.isfinite(d)
    tele = RIG.tele_mask()
    return mask[valid & tele].mean(), mask[valid & ~tele].mean()


def test_rates_on_valid_pixels():
    d = _disparity()
    sparse, mask = sample_sparse(d, RIG)
    rc, rs = _rates(d, mask)
    assert rc == pytest.approx(0.20, abs=0.01) and rs == pytest.approx(0.12, abs=0.01)
    assert not mask[~np.isfinite(d)].any()
    np.testing.assert_array_equal(sparse[mask], d[mask])
    assert np.all(sparse[~mask] == 0)


def test_no_surround_values_no_surround_samples():
    d = np.where(RIG.tele_mask(), _disparity(0.0), np.nan)
    _, mask = sample_sparse(d, RIG)
    assert not mask[RIG.surround_mask()].any()
    assert mask[RIG.tele_mask()].mean() == pytest.approx(0.20, abs=0.01)


def test_deterministic_and_seeded():
    d = _disparity()
    a, ma = sample_sparse(d, RIG)
    b, mb = sample_sparse(d.copy(), RIG)
    np.testing.assert_array_equal(ma, mb)
    np.testing.assert_array_equal(a, b)
    _, mc = sample_sparse(d, RIG, SparseConfig(seed=1))
    assert (ma != mc).any()


def test_random_variant_differs_per_call_and_hits_rates():
    d = _disparity()
    rng = np.random.default_rng(0)
    _, m1 = sample_sparse_random(d, RIG, rng)
    _, m2 = sample_sparse_random(d, RIG, rng)
    assert (m1 != m2).any()
    for m in (m1, m2):
        rc, rs = _rates(d, m)
        assert rc == pytest.approx(0.20, abs=0.01) and rs == pytest.approx(0.12, abs=0.01)
