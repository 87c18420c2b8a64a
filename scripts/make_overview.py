"""Writes docs/images/overview.png: the Motorcycle tele-wide pair, its full-FOV disparity with the
service's default mode and the shipped models, and a bokeh focused on the motorcycle.

    .venv/bin/python scripts/make_overview.py [MODE] [STEREO]
"""

import sys
from pathlib import Path

import cv2
import numpy as np

from app.formats import colorize
from app.inference.modes import DEFAULT_MODE
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
from app.render import render_bokeh
from app.training.datasets import motorcycle_sample

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    mode = sys.argv[1] if len(sys.argv) > 1 else DEFAULT_MODE
    s = motorcycle_sample()
    pipe = Pipeline(ModelRegistry.load(REPO / "model_store"))
    stereo = sys.argv[2] if len(sys.argv) > 2 else pipe.default_stereo(mode).value
    res = pipe.run(PipelineRequest(s.wide, s.tele, s.rig, mode, stereo))
    H, W = s.wide.shape[:2]
    wide = s.wide.copy()
    x0, y0, x1, y1 = s.rig.tele_rect
    cv2.rectangle(wide, (x0, y0), (x1 - 1, y1 - 1), (255, 255, 0), 2)
    tele = cv2.resize(s.tele, (W, H), interpolation=cv2.INTER_LINEAR)
    lo, hi = np.nanpercentile(s.disparity, [1, 99])
    disp = colorize(res.disparity, lo, hi)
    gt = colorize(s.disparity, lo, hi)
    bokeh = render_bokeh(s.wide, res.disparity, (410, 205))
    labels = ["wide (tele FOV outlined)", "tele", f"disparity: {mode}/{stereo}", "ground truth", "bokeh, focus (410, 205)"]
    tiles = [wide, tele, disp, gt, bokeh]
    for t, label in zip(tiles, labels):
        cv2.putText(t, label, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 4, cv2.LINE_AA)
        cv2.putText(t, label, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2, cv2.LINE_AA)
    top = np.concatenate(tiles[:3], 1)
    bottom = np.concatenate(tiles[3:] + [np.full_like(wide, 255)], 1)
    sheet = cv2.resize(np.concatenate([top, bottom], 0), None, fx=0.6, fy=0.6, interpolation=cv2.INTER_AREA)
    out = REPO / "docs" / "images" / "overview.png"
    cv2.imwrite(str(out), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
