"""A contact sheet of samples for a person to look at: wide | tele | disparity | occlusion per row.

    python -m app synth-preview /tmp/synth_preview.png --hw 192x640 --seeds 0,1 --families street,indoor,layers
"""

from __future__ import annotations


import cv2
import numpy as np

from app.formats import colorize
from app.synth.sample import TeleWideSample


def contact_sheet(samples: list[TeleWideSample], width: int = 480) -> np.ndarray:
    """(rows, 4 * width, 3) uint8 RGB; the tele rect is outlined in the wide image, occluded pixels
    are red over the wide image, invalid disparity is black."""
    rows = []
    for s in samples:
        H, W = s.rig.wide_hw
        h = round(H * width / W)
        wide = s.wide.copy()
        x0, y0, x1, y1 = s.rig.tele_rect
        cv2.rectangle(wide, (x0, y0), (x1 - 1, y1 - 1), (255, 255, 0), max(1, W // 400))
        occ = (s.wide * 0.5).astype(np.uint8)
        occ[s.occlusion] = (255, 0, 0)
        tiles = [wide, s.tele, colorize(s.disparity, 0.0), occ]
        tiles = [cv2.resize(t, (width, h), interpolation=cv2.INTER_AREA) for t in tiles]
        row = np.concatenate(tiles, axis=1)
        cv2.putText(row, s.name, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(row)
    return np.concatenate(rows, axis=0)


def write_preview(out: str, hw: tuple[int, int] | None, seeds: list[int], families: list[str]) -> None:
    """Render ``seeds`` x ``families`` and write their contact sheet to ``out`` (PNG)."""
    from app.synth.generate import make_sample

    samples = [make_sample(seed, fam, hw) for fam in families for seed in seeds]
    cv2.imwrite(out, cv2.cvtColor(contact_sheet(samples), cv2.COLOR_RGB2BGR))
