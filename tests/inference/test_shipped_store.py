"""The models we ship: they load with verified checksums, and on the real Motorcycle pair the default mode
beats the no-model `prop` mode, as the README's accuracy table says."""

from pathlib import Path

import numpy as np

from app.evaluation.metrics import MetricAccumulator
from app.inference.modes import DEFAULT_MODE, FALLBACK_MODE
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.training.datasets import motorcycle_sample

STORE = Path(__file__).resolve().parents[2] / "model_store"


def test_every_shipped_model_loads_and_the_default_mode_beats_prop_on_motorcycle():
    registry = ModelRegistry.load(STORE)
    cards = registry.cards()
    assert {c.name for c in cards} == {"mt-tw-smnet", "rgbd-shg-sidenet", "shg-fusion"}
    assert all(c.loaded for c in cards), [(c.name, c.error) for c in cards if not c.loaded]
    pipeline = Pipeline(registry)
    s = motorcycle_sample()
    d1 = {}
    for mode in (DEFAULT_MODE, FALLBACK_MODE):
        out = pipeline.run(PipelineRequest(s.wide, s.tele, s.rig, mode, "classical")).disparity
        assert out.shape == s.disparity.shape and np.isfinite(out).mean() > 0.99
        acc = MetricAccumulator()
        acc.add(out, s.disparity, s.rig)
        d1[mode] = acc.result()["d1_all"]
    assert d1[DEFAULT_MODE] < d1[FALLBACK_MODE], d1
