"""The model store: manifests, sha256 verification, safe loading."""

import json
import shutil

import pytest
import torch

from app.errors import ModelIntegrityError
from app.inference.model_store import latest_versions, load_network, promote, read_manifest
from app.inference.registry import ModelRegistry


def test_every_tiny_model_loads_with_its_card(tiny_store):
    reg = ModelRegistry.load(tiny_store)
    cards = {c.name: c for c in reg.cards()}
    assert set(cards) == {"mt-tw-smnet", "rgbd-shg-sidenet", "rgbd-shg-sidenet-allkinds", "shg-fusion"}
    for c in cards.values():
        assert c.loaded and len(c.sha256) == 64 and c.error is None
        vdir = latest_versions(tiny_store)[c.name]
        assert (vdir / "MODEL_CARD.md").read_text().startswith(f"# {c.name}")


def test_a_corrupt_weights_file_is_refused(tiny_store, tmp_path):
    store = tmp_path / "store"
    shutil.copytree(tiny_store, store)
    vdir = latest_versions(store)["shg-fusion"]
    data = bytearray((vdir / "model.safetensors").read_bytes())
    data[-1] ^= 0xFF
    (vdir / "model.safetensors").write_bytes(bytes(data))
    with pytest.raises(ModelIntegrityError, match="sha256"):
        load_network(vdir)
    for build in (True, False):  # a worker's registry and the web process's catalogue refuse it alike
        reg = ModelRegistry.load(store, build=build)
        card = next(c for c in reg.cards() if c.name == "shg-fusion")
        assert not card.loaded and "sha256" in card.error
        assert not reg.has("shg-fusion") and reg.has("mt-tw-smnet")


def test_a_catalogue_verifies_every_model_and_builds_none(tiny_store):
    built, catalogue = ModelRegistry.load(tiny_store), ModelRegistry.load(tiny_store, build=False)
    assert catalogue.cards() == built.cards()
    for card in catalogue.cards():
        assert catalogue.has(card.name) and catalogue.tag(card.name) == built.get(card.name).tag
        with pytest.raises(KeyError, match="not built in this process"):
            catalogue.get(card.name)


def test_the_store_knows_every_network_by_name():
    from app.inference.model_store import ARCHITECTURES
    from app.nets.registry import NETWORKS

    assert sorted(ARCHITECTURES) == sorted(NETWORKS)


def test_a_manifest_with_an_unknown_architecture_is_refused(tiny_store, tmp_path):
    store = tmp_path / "store"
    shutil.copytree(tiny_store, store)
    vdir = latest_versions(store)["mt-tw-smnet"]
    m = json.loads((vdir / "manifest.json").read_text())
    m["architecture"] = "os.system"
    (vdir / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelIntegrityError, match="unknown architecture"):
        read_manifest(vdir)


def test_loaded_weights_equal_the_saved_ones(tiny_store):
    from safetensors.torch import load_file

    vdir = latest_versions(tiny_store)["rgbd-shg-sidenet"]
    net, manifest = load_network(vdir)
    saved = load_file(str(vdir / "model.safetensors"))
    for k, v in net.state_dict().items():
        assert torch.equal(v, saved[k]), k
    assert manifest.preprocessing.work_width == 160
    assert not net.training


def test_the_highest_version_wins(tiny_store, tmp_path):
    store = tmp_path / "store"
    shutil.copytree(tiny_store, store)
    src = latest_versions(store)["shg-fusion"]
    newer = src.parent / "0.10.0"
    shutil.copytree(src, newer)
    m = json.loads((newer / "manifest.json").read_text())
    m["version"] = "0.10.0"
    (newer / "manifest.json").write_text(json.dumps(m))
    (src.parent / "0.9.0").mkdir()
    assert latest_versions(store)["shg-fusion"].name == "0.10.0"


def test_promote_copies_a_verified_version_and_records_where_it_came_from(tiny_store, tmp_path):
    src = latest_versions(tiny_store)["shg-fusion"]
    target = promote(src, tmp_path, "1.2.3", "won the ablation", notes="measured shortfalls here")
    m = read_manifest(target)
    assert m.version == "1.2.3" and m.notes == "measured shortfalls here"
    assert "won the ablation" in m.training["promoted_from"] and m.sha256 == read_manifest(src).sha256
    assert ModelRegistry.load(tmp_path).get("shg-fusion").tag == "shg-fusion@1.2.3"
    assert "1.2.3" in (target / "MODEL_CARD.md").read_text()
    with pytest.raises(FileExistsError):
        promote(src, tmp_path, "1.2.3", "again")
    broken = tmp_path / "broken"
    shutil.copytree(src, broken)
    (broken / "model.safetensors").write_bytes(b"not weights")
    with pytest.raises(ModelIntegrityError):
        promote(broken, tmp_path, "2.0.0", "corrupt")
    assert not (tmp_path / "shg-fusion" / "2.0.0").exists()
