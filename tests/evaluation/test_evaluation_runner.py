"""The evaluate command end to end on two small synthetic test samples."""

import json
import shutil

from app.cli import main
from app.inference.model_store import latest_versions, read_manifest


def test_evaluate_reports_baselines_and_modes_and_writes_cards(tiny_store, tmp_path, capsys):
    store = tmp_path / "store"
    shutil.copytree(tiny_store, store)
    out, md = tmp_path / "eval.json", tmp_path / "eval.md"
    assert main(["evaluate", "--dataset", "synth-test", "--dataset", "synth-val", "--n", "2", "--hw", "64x192",
                 "--modes", "prop,full", "--store", str(store), "--json", str(out), "--markdown", str(md),
                 "--write-cards"]) == 0
    table = capsys.readouterr().out
    assert "| synth-test | sgbm+rowfill |" in table and "| synth-test | full/learned |" in table
    rows = json.loads(out.read_text())
    report = md.read_text()
    # one table per dataset, headed by the command that reproduces it
    assert "## synth-test (2 samples)" in report and "## synth-val (2 samples)" in report
    assert "python -m app evaluate --dataset synth-test --dataset synth-val" in report
    assert report.count("| synth-val | full/learned |") == 1
    methods = {r["method"] for r in rows}
    assert {"sgbm+rowfill", "sgbm-w", "prop/classical", "prop/learned", "full/learned", "full/classical"} <= methods
    assert {r["dataset"] for r in rows} == {"synth-test", "synth-val"}
    for r in rows:
        assert r["samples"] == 2 and 0 <= r["d1_all"] <= 100
    # sgbm-w has no estimate outside the tele FOV: its surround is all wrong by construction
    assert next(r for r in rows if r["method"] == "sgbm-w")["d1_sur"] == 100.0
    m = read_manifest(latest_versions(store)["shg-fusion"])
    ev = m.metrics["evaluation"]
    assert {"full/learned", "full/classical", "sgbm+rowfill"} <= {r["method"] for r in ev}
    assert m.metrics["evaluation_command"].startswith("python -m app evaluate")
    assert "full/learned" in (latest_versions(store)["shg-fusion"] / "MODEL_CARD.md").read_text()


def test_paper_findings_are_checked_with_their_numbers():
    from app.evaluation.runner import paper_findings

    def row(method, d1_all, d1_cen, d1_sur):
        return {"method": method, "d1_all": d1_all, "d1_cen": d1_cen, "d1_sur": d1_sur}

    rows = [row("sm/learned", 50, 10, 60), row("side/learned", 40, 30, 45), row("rgbd/learned", 35, 12, 40),
            row("full/learned", 30, 9, 37), row("prop/classical", 20, 5, 25)]
    lines = paper_findings(rows)
    assert len(lines) == 4 and all(line.startswith("- holds") for line in lines)
    rows[3] = row("full/learned", 45, 9, 50)  # worse than rgbd, and above 0.8 x sm = 40
    lines = paper_findings(rows)
    assert "does not hold" in lines[2] and "`rgbd/learned`" in lines[2] and "does not hold" in lines[3]
    assert paper_findings(rows[:2]) == []  # a missing mode: nothing to check


def test_realstereo_val_is_reported_per_kind_beside_the_paper(fake_realstereo, tiny_store, tmp_path, capsys):
    md = tmp_path / "real.md"
    assert main(["evaluate", "--dataset", f"realstereo:{fake_realstereo}", "--split", "val", "--modes", "prop",
                 "--stereo", "classical", "--store", str(tiny_store), "--markdown", str(md)]) == 0
    table = capsys.readouterr().out
    assert "| realstereo-val/kitti | prop/classical |" in table
    assert "| realstereo-val/middlebury | prop/classical |" in table
    report = md.read_text()
    assert "## realstereo-val/kitti (1 samples)" in report and "## realstereo-val/middlebury (1 samples)" in report
    assert "paper, KITTI 2015 val" in report
    # the train split is not evaluated when val is asked for
    assert main(["evaluate", "--dataset", f"realstereo:{fake_realstereo}", "--split", "train", "--modes", "prop",
                 "--stereo", "classical", "--store", str(tiny_store), "--per-scene"]) == 0
    out = capsys.readouterr().out
    assert "| realstereo-train/kitti | sgbm+rowfill |" in out
    # one row per scene too, for targets that must hold on every scene
    assert "| realstereo-train/middlebury:middlebury2003_teddy | prop/classical |" in out
    assert out.count("| realstereo-train/kitti:kitti2012_") == 2 * 3  # two frames x three methods
