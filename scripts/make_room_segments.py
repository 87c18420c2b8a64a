"""Draws docs/images/room_segments.png: two rooms' `prop` answers before (no segment planes) and after, beside
the wide image and the ground truth, with each map's D1-all. Reads ../shared/realstereo.

    .venv/bin/python scripts/make_room_segments.py [--root ../shared/realstereo]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from app.evaluation.metrics import evaluate_map
from app.formats import colorize
from app.fusion.completion import CompletionConfig
from app.inference.modes import StereoSource
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.training.realstereo import read_real_scene, read_scene_table

ROOMS = ("middeval3Q_Recycle", "middlebury2006_Wood1_third")  # both in the validation split
OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "room_segments.png"


def _tile(image: np.ndarray, label: str, width: int) -> np.ndarray:
    tile = cv2.resize(image, (width, round(image.shape[0] * width / image.shape[1])), interpolation=cv2.INTER_AREA)
    cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("../shared/realstereo"))
    root = ap.parse_args().root
    table = {s.name: s for s in read_scene_table(root)}
    base = CompletionConfig()
    configs = {"before": replace(base, segments=replace(base.segments, enabled=False)), "after": base}
    pipeline = Pipeline(ModelRegistry.empty())
    rows = []
    for name in ROOMS:
        s = read_real_scene(root, table[name])
        maps = pipeline.prop_variants(PipelineRequest(s.wide, s.tele, s.rig, "prop", StereoSource.classical), configs)
        lo, hi = np.nanpercentile(s.disparity, [1, 99])
        wide = s.wide.copy()
        x0, y0, x1, y1 = s.rig.tele_rect
        cv2.rectangle(wide, (x0, y0), (x1 - 1, y1 - 1), (255, 255, 0), 2)
        tiles = [_tile(wide, f"{name}: wide, tele FOV", 360), _tile(colorize(s.disparity, lo, hi), "ground truth", 360)]
        for label, est in maps.items():
            d1 = evaluate_map(est.disparity, s.disparity, s.rig)["d1_all"]
            tiles.append(_tile(colorize(est.disparity, lo, hi), f"prop {label}: D1 {d1:.1f} %", 360))
        h = max(t.shape[0] for t in tiles)
        rows.append(np.hstack([np.pad(t, ((0, h - t.shape[0]), (0, 4), (0, 0))) for t in tiles]))
    w = max(r.shape[1] for r in rows)
    sheet = np.vstack([np.pad(r, ((0, 4), (0, w - r.shape[1]), (0, 0))) for r in rows])
    cv2.imwrite(str(OUT), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
