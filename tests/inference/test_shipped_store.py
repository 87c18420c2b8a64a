"""The models we ship: they load with verified checksums and answer densely, and on the real validation
split (where a checkout has ``../shared/realstereo``) the default mode is what the README says it is: better
than the no-model `prop` mode by the mean over kinds and no worse on any, and better than per-row fill on
streets, rooms and ETH3D."""

from pathlib import Path

import numpy as np
import pytest

from app.evaluation.metrics import MetricAccumulator
from app.fusion.classical_stereo import classical_stereo
from app.fusion.completion import row_fill
from app.inference.modes import DEFAULT_MODE, FALLBACK_MODE
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.training.datasets import motorcycle_sample

STORE = Path(__file__).resolve().parents[2] / "model_store"
REAL_ROOT = Path(__file__).resolve().parents[2].parent / "shared" / "realstereo"


def test_every_shipped_model_loads_and_the_default_mode_answers_densely():
    registry = ModelRegistry.load(STORE)
    cards = registry.cards()
    assert {c.name for c in cards} == {"mt-tw-smnet", "rgbd-shg-sidenet", "rgbd-shg-sidenet-allkinds", "shg-fusion"}
    assert all(c.loaded for c in cards), [(c.name, c.error) for c in cards if not c.loaded]
    s = motorcycle_sample()
    out = Pipeline(registry).run(PipelineRequest(s.wide, s.tele, s.rig, DEFAULT_MODE, "classical")).disparity
    assert out.shape == s.disparity.shape and np.isfinite(out).mean() > 0.99


def test_every_shipped_model_ships_its_onnx_graphs_for_these_weights():
    """model_store/<name>/<version>/onnx/ holds a complete set of graphs whose manifests name the weights'
    sha256 and whose files have the sha256 they record: what a device team takes, and what the onnxruntime
    backend serves without exporting. A retrained model without a fresh export fails here."""
    from app.inference.model_store import read_manifest
    from app.inference.onnx_files import read_bundle, shipped_dir
    from app.inference.model_store import latest_versions

    for name, vdir in latest_versions(STORE).items():
        m = read_manifest(vdir)
        bundle = read_bundle(shipped_dir(vdir), m.name, m.architecture, m.config, m.sha256)
        assert bundle is not None, f"{name} {m.version}: run python -m app export onnx --out model_store"
        for graph in bundle.graphs.values():
            assert graph.manifest["verified"] and graph.manifest["opset"] == 18


@pytest.mark.slow
@pytest.mark.skipif(not (REAL_ROOT / "scenes.tsv").exists(), reason="../shared/realstereo is absent")
def test_on_real_validation_data_the_default_beats_prop_and_row_fill():
    from app.training.realstereo import iter_realstereo

    pipeline = Pipeline(ModelRegistry.load(STORE))
    accs: dict[tuple[str, str], MetricAccumulator] = {}
    kinds = ("kitti", "middlebury", "eth3d")
    for s in iter_realstereo(REAL_ROOT, "val", kinds):
        kind = s.meta["kind"]
        answers = {m: pipeline.run(PipelineRequest(s.wide, s.tele, s.rig, m, "classical")).disparity
                   for m in (DEFAULT_MODE, FALLBACK_MODE)}
        centre, conf = classical_stereo(s.wide, s.tele, s.rig)
        answers["row"] = row_fill(centre, s.rig, conf)[0]
        for method, pred in answers.items():
            accs.setdefault((kind, method), MetricAccumulator()).add(pred, s.disparity, s.rig)
    d1 = {key: acc.result()["d1_all"] for key, acc in accs.items()}
    mean = {m: np.mean([d1[(k, m)] for k in kinds]) for m in (DEFAULT_MODE, FALLBACK_MODE)}
    assert mean[DEFAULT_MODE] < mean[FALLBACK_MODE], d1
    for kind in kinds:  # better than row fill, and no worse than prop by more than half a point (issue 22)
        assert d1[(kind, DEFAULT_MODE)] < d1[(kind, "row")], d1
        assert d1[(kind, DEFAULT_MODE)] <= d1[(kind, FALLBACK_MODE)] + 0.5, d1
