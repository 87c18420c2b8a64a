"""Fixtures shared across the test tree: tiny model stores, a rendered tele-wide pair, and a small folder
laid out as ``../shared/realstereo`` is (so the real-data code runs on a fresh clone without it).

The tiny store holds all three networks in their "tiny" profile with random weights. It is written to
a temporary folder for the test session only and is never shipped: it exercises loading, sha256
verification and every fusion mode, not accuracy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

TEST_VERSION = "0.0.0-test"


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import torch

    from app.inference.model_store import Preprocessing, save_model
    from app.nets.registry import NETWORKS, build_network, network_config

    store = tmp_path_factory.mktemp("tiny_store")
    torch.manual_seed(0)
    from app.inference.modes import RGBD_ALLKINDS, RGBD_SIDENET

    # every architecture under its own name, and the all-kinds RGBD-SHG-SIDENet (anchored) beside the street one
    for name, architecture, reference in [(n, n, None) for n in NETWORKS] + [(RGBD_ALLKINDS, RGBD_SIDENET, 6.0)]:
        cfg = network_config(architecture, "tiny")
        config = cfg.to_dict()
        net = build_network(architecture, config)
        save_model(store, name, TEST_VERSION, net, architecture, "tiny", config,
                   Preprocessing(work_width=160, maxdisp=int(config["maxdisp"]),
                                 input_multiple=int(config["input_multiple"]), scale_reference_px=reference),
                   training={"data": "none: random initialisation, TEST ONLY"},
                   notes="Written by tests/conftest.py for the test session; random weights, never shipped.")
    # the shipped hole selector (fitted, not random), so a street closes its holes as the service's does
    import shutil

    from app.fusion.completion.hole_selector import REPO_STORE, SELECTOR_DIR

    shutil.copytree(REPO_STORE / SELECTOR_DIR, store / SELECTOR_DIR)
    return store


@pytest.fixture(scope="session")
def empty_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("empty_store")


@dataclass(frozen=True)
class Pair:
    """A rendered pair: the wide image is the left view, the tele image the right view's centred tele
    rectangle (zoom 2) at twice the wide resolution, so both have the same pixel count; the scene is a
    fronto-parallel textured plane at ``disparity_px`` wide pixels."""

    wide: np.ndarray
    tele: np.ndarray
    disparity_px: float

    def png(self, which: str) -> bytes:
        return encode(getattr(self, which), ".png")

    def jpeg(self, which: str) -> bytes:
        return encode(getattr(self, which), ".jpg")


def encode(rgb: np.ndarray, ext: str) -> bytes:
    ok, buf = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return buf.tobytes()


def render_pair(hw: tuple[int, int] = (96, 256), disparity_px: int = 3, seed: int = 0) -> Pair:
    H, W = hw
    rng = np.random.default_rng(seed)
    margin = 8 * disparity_px + 8
    hi = np.zeros((2 * H, 2 * W + margin, 3), np.float32)
    for scale in (2, 4, 8, 16):  # multi-scale texture, so block matching has something to match
        small = rng.uniform(0, 255, size=(2 * H // scale + 1, (2 * W + margin) // scale + 1, 3)).astype(np.float32)
        hi += cv2.resize(small, (hi.shape[1], hi.shape[0]), interpolation=cv2.INTER_CUBIC)
    hi = np.clip(hi / 4, 0, 255).astype(np.uint8)
    wide = cv2.resize(hi[:, :2 * W], (W, H), interpolation=cv2.INTER_AREA)
    rw, rh = W // 2, H // 2
    x0, y0 = (W - rw) // 2, (H - rh) // 2
    d = 2 * disparity_px  # tele pixels
    tele = np.ascontiguousarray(hi[2 * y0:2 * (y0 + rh), 2 * x0 + d:2 * (x0 + rw) + d])
    return Pair(np.ascontiguousarray(wide), tele, float(disparity_px))


def render_street_pair(hw: tuple[int, int] = (120, 384), zoom: int = 2):
    """A rendered street: a textured road whose disparity grows from 0 at its horizon (row 48, 40 % of the
    height) toward the bottom, far structure (d = 1) above it. Returns (wide, tele, rig)."""
    from app.geometry import TeleWideRig

    rng = np.random.default_rng(3)
    H, W = hw
    h, w = H * zoom, W * zoom
    tex = cv2.resize(rng.random((h // 3, w // 3)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
    tex = (np.clip(tex, 0, 1) * 255).astype(np.uint8)
    rows = np.arange(h, dtype=np.float32)[:, None] / zoom
    disp = np.broadcast_to(np.maximum(1.0, 0.5 * (rows - 48.0)), (h, w)).astype(np.float32) * zoom
    # the right view at tele resolution: right(x) = left(x + d)
    mx = (np.arange(w, dtype=np.float32)[None, :] + disp).astype(np.float32)
    my = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w)).astype(np.float32)
    right = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    rig = TeleWideRig.centred(hw, zoom=float(zoom))
    x0, y0, x1, y1 = rig.tele_rect
    wide = cv2.resize(tex, (W, H), interpolation=cv2.INTER_AREA)
    tele = right[y0 * zoom:y1 * zoom, x0 * zoom:x1 * zoom]
    return np.repeat(wide[..., None], 3, -1), np.ascontiguousarray(np.repeat(tele[..., None], 3, -1)), rig


@pytest.fixture(scope="session")
def street_pair():
    return render_street_pair()


@pytest.fixture(scope="session")
def pair() -> Pair:
    return render_pair()


@pytest.fixture(scope="session")
def make_pair():
    """:func:`render_pair`, for tests that need a pair of another size or disparity."""
    return render_pair


@pytest.fixture(scope="session")
def large_pair() -> Pair:
    """0.16 MP: larger than the smallest working budget a request may ask for (65536 pixels)."""
    return render_pair((256, 640), disparity_px=6)


# -- a small real-stereo folder ------------------------------------------------------------------
REALSTEREO_HEADER = "scene\tdataset\twidth\theight\tgt_file\tscale_divisor\tdmin\tdmax\tvalid_frac\tsynthetic\n"


def _textured(rng: np.random.Generator, hw: tuple[int, int]) -> np.ndarray:
    small = rng.integers(0, 255, (hw[0] // 4 + 1, hw[1] // 4 + 1), dtype=np.uint8)
    return cv2.resize(small, (hw[1], hw[0]), interpolation=cv2.INTER_CUBIC)


def _write_scene(root: Path, name: str, disparity: float, sparse: bool, rng: np.random.Generator,
                 hw: tuple[int, int] = (96, 256)) -> None:
    """A fronto-parallel textured plane at ``disparity`` px: right = left shifted left by it."""
    folder = root / name
    folder.mkdir(parents=True)
    d = int(disparity)
    big = _textured(rng, (hw[0], hw[1] + d))
    left, right = big[:, d:], big[:, :hw[1]]
    grey = sparse  # KITTI 2012 is grey, Middlebury colour
    for img, file in ((left, "left.png"), (right, "right.png")):
        cv2.imwrite(str(folder / file), img if grey else np.dstack([img, img // 2, 255 - img]))
    if sparse:  # KITTI: uint16, d * 256, 0 = no LiDAR point, a few rows only
        gt = np.zeros(hw, np.uint16)
        gt[40:, ::3] = d * 256
        cv2.imwrite(str(folder / "disp_left.png"), gt)
    else:  # Middlebury: uint8 d * scale
        cv2.imwrite(str(folder / "disp_left.png"), np.full(hw, d * 4, np.uint8))


@pytest.fixture(scope="session")
def fake_realstereo(tmp_path_factory) -> Path:
    """Scenes with the names of real ones, so the committed split file places them: two KITTI train frames,
    one KITTI val frame, a Middlebury train room and a val room."""
    root = tmp_path_factory.mktemp("realstereo")
    from app.training.realstereo import load_split

    split = load_split()
    kitti_train = [n for n in split["train"] if n.startswith("kitti2012")][:2]
    kitti_val = [n for n in split["val"] if n.startswith("kitti2012")][:1]
    rooms = ["middlebury2003_teddy", "middlebury2003_cones"]
    rng = np.random.default_rng(0)
    rows = []
    for name in kitti_train + kitti_val:
        _write_scene(root, name, 12, True, rng)
        rows.append(f"{name}\tKITTI 2012\t256\t96\tdisp_left.png\t256\t12\t12\t0.1\t0\n")
    for name in rooms:
        _write_scene(root, name, 9, False, rng)
        rows.append(f"{name}\tMiddlebury\t256\t96\tdisp_left.png\t4\t9\t9\t1.0\t0\n")
    (root / "scenes.tsv").write_text(REALSTEREO_HEADER + "".join(rows))
    return root




@pytest.fixture(scope="session")
def shipped_onnx(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped model store's networks exported to ONNX (``python -m app export onnx``) into a cache folder
    of this test session: real files, exported and checked against PyTorch once, shared by the ONNX tests.
    Skipped without the ``.[onnx]`` extra, except in CI (CI=true), which installs it and must run them."""
    import os

    if not os.environ.get("CI"):
        for module in ("onnx", "onnxruntime", "onnxscript"):
            pytest.importorskip(module, reason="the ONNX tests need the .[onnx] extra")
    from app.cli import DEFAULT_STORE, main

    if os.environ.get("TW_TEST_ONNX_CACHE"):  # a developer's warm cache, to iterate on the tests; CI exports anew
        return Path(os.environ["TW_TEST_ONNX_CACHE"])
    cache = tmp_path_factory.mktemp("onnx_cache")
    assert main(["export", "onnx", "--store", str(DEFAULT_STORE), "--onnx-cache", str(cache)]) == 0
    return cache
