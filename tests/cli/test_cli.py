"""The command line, run as a user runs it: real files in, real files out."""

import subprocess
import sys

import cv2
import numpy as np
import pytest

from app import formats
from app.cli import build_parser, main


@pytest.fixture
def pair_files(tmp_path, pair):
    w, t = tmp_path / "wide.png", tmp_path / "tele.png"
    cv2.imwrite(str(w), cv2.cvtColor(pair.wide, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(t), cv2.cvtColor(pair.tele, cv2.COLOR_RGB2BGR))
    return w, t


def test_predict_writes_each_format(tmp_path, pair_files, empty_store, pair):
    w, t = pair_files
    H, W = pair.wide.shape[:2]
    for name in ("d.png", "d.npy", "d.pfm"):
        out = tmp_path / name
        assert main(["predict", "--wide", str(w), "--tele", str(t), "--out", str(out), "--store", str(empty_store)]) == 0
        d = formats.decode_disparity_upload(out.read_bytes())
        assert d.shape == (H, W)
        assert np.nanmedian(np.abs(d - pair.disparity_px)) < 1.0
    ply = tmp_path / "p.ply"
    conf = tmp_path / "c.npy"
    main(["predict", "--wide", str(w), "--tele", str(t), "--out", str(ply), "--focal-px", "200", "--baseline-m",
          "0.1", "--confidence", str(conf), "--store", str(empty_store)])
    pts, cols = formats.decode_ply(ply.read_bytes())
    assert len(pts) > 0.9 * H * W and np.nanmedian(pts[:, 2]) == pytest.approx(200 * 0.1 / pair.disparity_px, rel=0.2)
    c = np.load(conf)
    assert c.shape == (H, W) and 0 <= c.min() and c.max() <= 1


def test_a_mode_without_its_model_fails_with_the_model_named(pair_files, empty_store, tmp_path):
    w, t = pair_files
    with pytest.raises(SystemExit, match="rgbd-shg-sidenet"):
        main(["predict", "--wide", str(w), "--tele", str(t), "--out", str(tmp_path / "x.png"), "--mode", "full",
              "--store", str(empty_store)])


def test_bokeh_reuses_a_disparity(pair_files, tmp_path, pair):
    w, _ = pair_files
    d = np.full(pair.wide.shape[:2], 4.0, np.float32)
    d[:, : d.shape[1] // 2] = 20.0
    np.save(tmp_path / "d.npy", d)
    out = tmp_path / "b.png"
    assert main(["bokeh", "--wide", str(w), "--disparity", str(tmp_path / "d.npy"), "--focus", "10,10",
                 "--out", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img.shape == pair.wide.shape
    with pytest.raises(SystemExit, match="focus"):
        main(["bokeh", "--wide", str(w), "--disparity", str(tmp_path / "d.npy"), "--focus", "9999,10",
              "--out", str(out)])


def test_rig_auto_finds_a_perturbed_tele_and_refuses_a_flat_one(tmp_path, empty_store, capsys):
    import json

    from skimage.data import stereo_motorcycle

    from app.geometry.tele_mapping import perturbed_map, render_tele
    from app.training.datasets import motorcycle_sample

    s = motorcycle_sample()
    tele = render_tele(np.ascontiguousarray(stereo_motorcycle()[1]), perturbed_map(s.rig, 0.97, -0.5, 6.0),
                       s.rig.tele_hw)
    w, t, out = tmp_path / "w.png", tmp_path / "t.png", tmp_path / "d.npy"
    cv2.imwrite(str(w), cv2.cvtColor(s.wide, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(t), cv2.cvtColor(tele, cv2.COLOR_RGB2BGR))
    args = ["predict", "--wide", str(w), "--tele", str(t), "--out", str(out), "--mode", "sm", "--stereo",
            "classical", "--store", str(empty_store), "--rig", "auto"]
    assert main(args) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("tele rig: "))
    rig = json.loads(line.removeprefix("tele rig: "))
    assert rig["source"] == "auto" and rig["scale"] == pytest.approx(0.97, rel=0.002)
    assert rig["rotation_deg"] == pytest.approx(-0.5, abs=0.05)
    cv2.imwrite(str(t), np.full((250, 370, 3), 90, np.uint8))
    with pytest.raises(SystemExit, match="tele_rect"):
        main(args)


def test_module_entry_point_prints_help():
    r = subprocess.run([sys.executable, "-m", "app", "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "predict" in r.stdout and "serve" in r.stdout


def test_prepare_writes_the_cache_a_train_config_reads(tmp_path):
    cache = tmp_path / "cache"
    config = tmp_path / "train.yaml"
    config.write_text(f"name: rgbd-shg-sidenet\narchitecture: rgbd-shg-sidenet\nwork_width: 96\n"
                      f"data: {{cache_dir: {cache}, families: [street], hw: [32, 96], n_train: 2, n_val: 1}}\n")
    assert main(["prepare", "--config", str(config), "--workers", "1"]) == 0
    assert sorted(p.name for p in (cache / "train").glob("*.npz")) == ["000000.npz", "000001.npz"]
    assert len(list((cache / "val").glob("*.npz"))) == 1
    assert main(["prepare", "--config", str(config), "--workers", "1"]) == 0  # complete: nothing to do



def test_every_command_is_there_in_its_order():
    """The commands README documents, in the order --help lists them (one module a group adds them)."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert list(sub.choices) == ["predict", "bokeh", "serve", "synth", "train", "promote", "prepare", "evaluate",
                                 "real-check", "openapi", "synth-preview", "synth-bench", "tune", "demo-examples",
                                 "export", "bench-nets"]


def test_a_large_pair_runs_on_the_working_grid_and_comes_back_at_its_size(tmp_path, empty_store, large_pair, capsys):
    w, t = tmp_path / "w.png", tmp_path / "t.png"
    w.write_bytes(large_pair.png("wide"))
    t.write_bytes(large_pair.png("tele"))
    out = tmp_path / "d.npy"
    assert main(["predict", "--wide", str(w), "--tele", str(t), "--out", str(out), "--store", str(empty_store),
                 "--work-pixels", "65536"]) == 0
    assert "working grid 404x161" in capsys.readouterr().out
    d = np.load(out)
    assert d.shape == large_pair.wide.shape[:2] and abs(np.nanmedian(d) - large_pair.disparity_px) < 1.0
    with pytest.raises(SystemExit, match="work-pixels"):
        main(["predict", "--wide", str(w), "--tele", str(t), "--out", str(out), "--work-pixels", "100"])
