"""ONNX export of every shipped network, and ONNX Runtime as the pipeline's backend (issue 15).

The shipped store is exported once per session (``shipped_onnx``, via ``python -m app export onnx``, which
itself refuses a graph that misses PyTorch by 0.01 px); the tests then compare the graphs the backend
serves (the ones shipped in model_store/<name>/<version>/onnx/, which it prefers over the cache) with
PyTorch on real inputs: the Motorcycle pair through the pipeline's own
preprocessing, and a second size (a synthetic street at 1242x375, KITTI's size, whose working grid is
the smallest MT-TW-SMNet's graph accepts).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from app.evaluation.metrics import evaluate_map
from app.inference.model_store import latest_versions
from app.inference.modes import MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION
from app.inference.onnx_export import TOLERANCE_PX, check_inputs, size_limits
from app.inference.onnx_files import FORMAT, OPSET, find_bundle, read_bundle, sha256_file, shipped_dir
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.nets.outputs import estimates
from app.training.datasets import motorcycle_sample

STORE = Path(__file__).resolve().parents[2] / "model_store"
NAMES = (MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION)
# every graph runs in one of these: side (SIDE-only), ds_fgs (both branches), full/learned (SM, RGBD, fusion),
# full/classical and rgbd/classical (RGBD and fusion on the classical completion)
RUNS = (("side", "learned"), ("ds_fgs", "learned"), ("full", "learned"), ("full", "classical"),
        ("rgbd", "classical"))


def _street_1242x375():
    from app.synth import make_sample, split_seeds

    return make_sample(split_seeds("test", 1)[0], "street", hw=(375, 1242))


class _Recorder:
    """Stands in for a predictor's network and keeps every call's tensors, to replay them into ONNX Runtime."""

    def __init__(self, net) -> None:
        self.net, self.calls = net, []

    def __call__(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        return self.net(*args, **kwargs)


@pytest.fixture(scope="module")
def registries(shipped_onnx):
    torch_reg = ModelRegistry.load(STORE)
    ort_reg = ModelRegistry.load(STORE, backend="onnxruntime", onnx_cache=shipped_onnx)
    return torch_reg, ort_reg


@pytest.fixture(scope="module", params=["motorcycle", "street-1242x375"])
def compared(request, registries):
    """Every run of RUNS on one pair with both backends, plus the tensors each network was fed."""
    torch_reg, ort_reg = registries
    sample = motorcycle_sample() if request.param == "motorcycle" else _street_1242x375()
    recorders = {n: _Recorder(torch_reg.get(n).net) for n in NAMES}
    originals = {n: torch_reg.get(n).net for n in NAMES}
    for n in NAMES:
        torch_reg.get(n).net = recorders[n]
    try:
        rows = []
        for mode, stereo in RUNS:
            req = PipelineRequest(sample.wide, sample.tele, sample.rig, mode, stereo)
            rows.append((mode, stereo, Pipeline(torch_reg).run(req), Pipeline(ort_reg).run(req)))
    finally:
        for n in NAMES:
            torch_reg.get(n).net = originals[n]
    return request.param, sample, rows, recorders, ort_reg


def _max_diff(a, b) -> float:
    return float(np.abs(a.float().numpy() - b.float().numpy()).max())


def test_every_network_matches_pytorch_on_the_tensors_the_pipeline_feeds_it(compared):
    name_of_pair, _, _, recorders, ort_reg = compared
    for name in NAMES:
        engine = ort_reg.get(name).net
        assert ort_reg.get(name).backend == "onnxruntime"
        assert recorders[name].calls, f"{name} was not run"
        for args, kwargs in recorders[name].calls:
            with torch.inference_mode():
                ref, got = recorders[name].net(*args, **kwargs), engine(*args, **kwargs)
            for r, g in zip(estimates(ref), estimates(got), strict=True):
                assert (r is None) == (g is None)
                if r is None:
                    continue
                hw = tuple(args[0].shape[-2:])
                assert ort_reg.get(name).net.sessions  # ran in ONNX Runtime: the size is in the graphs' range
                diff = _max_diff(r.disparity, g.disparity)
                print(f"PARITY net {name_of_pair} {name} {hw}: max |disparity diff| {diff:.2e} working px")
                assert diff < TOLERANCE_PX, f"{name} on {name_of_pair} at {hw}: {diff} px"
                # confidence is a step function of the disparity at bin edges; away from those it agrees
                close = np.abs(r.confidence.numpy() - g.confidence.numpy()) < 1e-3
                assert close.mean() > 0.999, f"{name}: confidence differs on {1 - close.mean():.2%} of pixels"


def test_full_pipeline_outputs_and_d1_are_unchanged(compared):
    name_of_pair, sample, rows, _, _ = compared
    for mode, stereo, ref, got in rows:
        assert got.models == ref.models
        np.testing.assert_array_equal(np.isfinite(got.disparity), np.isfinite(ref.disparity))
        ok = np.isfinite(ref.disparity)
        diff = float(np.abs(got.disparity[ok] - ref.disparity[ok]).max())
        assert diff < TOLERANCE_PX, f"{mode}/{stereo} on {name_of_pair}: {diff} wide px"
        d1_ref = evaluate_map(ref.disparity, sample.disparity, sample.rig, sample.valid)
        d1_got = evaluate_map(got.disparity, sample.disparity, sample.rig, sample.valid)
        print(f"PARITY pipeline {name_of_pair} {mode}/{stereo}: max {diff:.2e} wide px; D1 all/cen/sur torch "
              + "/".join(f"{d1_ref[k]:.4f}" for k in ("d1_all", "d1_cen", "d1_sur")) + " onnxruntime "
              + "/".join(f"{d1_got[k]:.4f}" for k in ("d1_all", "d1_cen", "d1_sur")))
        for key in ("d1_all", "d1_cen", "d1_sur"):
            # a pixel whose error sits within ~1e-4 px of the 3 px / 5 % threshold may cross it: one such pixel
            # of the street's 466k is 0.0002 percentage points; the tables report two decimals
            assert abs(d1_got[key] - d1_ref[key]) < 0.005, f"{mode}/{stereo} {key}: {d1_got[key]} vs {d1_ref[key]}"


@pytest.mark.parametrize("where", ["shipped", "exported now"])
def test_the_manifests_tell_a_device_team_everything(shipped_onnx, where):
    """The files in model_store/<name>/<version>/onnx/, and those this session's export wrote."""
    import onnx

    for name, vdir in latest_versions(STORE).items():
        store_manifest = json.loads((vdir / "manifest.json").read_text())
        folder = shipped_dir(vdir) if where == "shipped" else shipped_onnx / store_manifest["sha256"]
        bundle = read_bundle(folder, name, store_manifest["architecture"], store_manifest["config"],
                             store_manifest["sha256"])
        assert bundle is not None, folder
        for role, graph in bundle.graphs.items():
            m = graph.manifest
            assert m["format"] == FORMAT and m["opset"] == OPSET and m["graph"] == role
            assert m["model"]["sha256"] == store_manifest["sha256"] and m["model"]["version"] == vdir.name
            assert m["onnx_sha256"] == sha256_file(graph.path)
            assert m["preprocessing"]["work_width"] == store_manifest["preprocessing"]["work_width"]
            assert m["normalisation"]["image"]["mean"] == store_manifest["config"]["mean"]
            assert m["sizes"]["min_height"] % m["sizes"]["multiple"] == 0
            assert all(max(r["max_abs_diff"][k] for k in r["max_abs_diff"] if k.endswith("disparity"))
                       < TOLERANCE_PX for r in m["verified"])
            proto = onnx.load(str(graph.path))
            onnx.checker.check_model(proto)
            assert [i.name for i in proto.graph.input] == [i["name"] for i in m["inputs"]]
            assert [o.name for o in proto.graph.output] == [o["name"] for o in m["outputs"]]
            for value in proto.graph.input:  # H and W are symbolic: one file for every accepted size
                dims = value.type.tensor_type.shape.dim
                assert dims[0].dim_value == 1 and dims[2].dim_param and dims[3].dim_param
        if name == RGBD_SIDENET:
            assert [i["name"] for i in bundle.graphs["main"].manifest["inputs"]] == ["image", "sparse", "valid",
                                                                                      "prior"]
            assert "prior_completion" in bundle.graphs["main"].manifest["preprocessing"]
        if name == MT_TW_SMNET:
            assert set(bundle.graphs) == {"sm_side", "sm", "side"}
            assert [i["name"] for i in bundle.graphs["side"].manifest["inputs"]] == ["left"]


def test_a_size_below_the_graph_range_runs_in_pytorch_with_the_same_answer(registries):
    _, ort_reg = registries
    pred = ort_reg.get(MT_TW_SMNET)
    limits = size_limits(pred.manifest)
    small = (limits["min_height"] - limits["multiple"], limits["min_width"])
    x = check_inputs(pred.manifest, small)
    with torch.inference_mode():
        got = pred.net(x["left"], x["right"], run_sm=True, run_side=True)
        ref = pred.net.fallback(x["left"], x["right"], run_sm=True, run_side=True)
    assert _max_diff(got.sm.disparity, ref.sm.disparity) == 0.0 and got.sm.disparity.shape[-2:] == small


def test_the_cache_refuses_an_altered_file_and_prefers_shipped_files(shipped_onnx, tmp_path):
    vdir = latest_versions(STORE)[SHG_FUSION]
    m = json.loads((vdir / "manifest.json").read_text())
    args = (SHG_FUSION, m["architecture"], m["config"], m["sha256"])
    copy = tmp_path / "copy"
    shutil.copytree(shipped_onnx / m["sha256"], copy)
    assert read_bundle(copy, *args) is not None
    data = bytearray((copy / "shg-fusion.onnx").read_bytes())
    data[-1] ^= 0xFF
    (copy / "shg-fusion.onnx").write_bytes(bytes(data))
    assert read_bundle(copy, *args) is None  # sha256 no longer the manifest's
    assert read_bundle(shipped_onnx / m["sha256"], SHG_FUSION, m["architecture"], m["config"], "0" * 64) is None

    store = tmp_path / "store"
    shutil.copytree(vdir, store / SHG_FUSION / vdir.name, ignore=shutil.ignore_patterns("onnx"))
    shutil.copytree(shipped_onnx / m["sha256"], store / SHG_FUSION / vdir.name / "onnx")
    found = find_bundle(store / SHG_FUSION / vdir.name, *args, cache_root=tmp_path / "empty-cache")
    assert found is not None and found.folder == store / SHG_FUSION / vdir.name / "onnx"


def test_the_registry_and_a_catalogue_report_the_backend_and_the_files(shipped_onnx, tmp_path):
    served = ModelRegistry.load(STORE, backend="onnxruntime", onnx_cache=shipped_onnx)
    for card in served.cards():
        assert card.loaded and card.backend == "onnxruntime", card.error
        bundle = served.get(card.name).net.bundle
        assert card.onnx == bundle.checksums() and all(len(v) == 64 for v in card.onnx.values())
    assert {c.backend for c in ModelRegistry.load(STORE, build=False).cards()} == {"torch"}

    # a catalogue never exports: before the files exist (a store that ships none, an empty cache) it says
    # so, and reports them once the workers have written them
    bare, cold = tmp_path / "store", tmp_path / "cold"
    shutil.copytree(STORE, bare, ignore=shutil.ignore_patterns("onnx"))
    catalogue = ModelRegistry.load(bare, build=False, backend="onnxruntime", onnx_cache=cold)
    assert all(c.backend == "onnxruntime" and c.onnx == {} for c in catalogue.cards())
    shutil.copytree(shipped_onnx, cold)
    written = {}
    for name, vdir in latest_versions(bare).items():
        m = json.loads((vdir / "manifest.json").read_text())
        written[name] = find_bundle(vdir, name, m["architecture"], m["config"], m["sha256"], cold).checksums()
    assert {c.name: c.onnx for c in catalogue.cards()} == written
