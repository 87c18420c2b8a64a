"""Writes the demo page's bundled example pairs into ``app/static/examples/``.

Two pairs, each a wide and a tele PNG plus an entry in ``examples.json`` that tells the page which rig
to send (so the server builds the same rig the pair was made with):

* ``street``: a rendered street scene (:func:`app.synth.make_sample`, KITTI size 1242 x 375, zoom 2,
  the tele at the wide image's pixel count), with the synthetic camera's focal length and baseline, so
  the page can show depth in metres. It is rendered with an ideal sensor (``camera_effects=False``):
  sensor noise would double the PNGs' size, and the page is a demo, not a benchmark.
* ``motorcycle``: Middlebury 2014's Motorcycle built as the paper builds its test data
  (:func:`app.training.datasets.motorcycle_sample`): the left view is the wide image, the right view's
  centred half-size crop the tele image. Zoom 2 with the tele's own (half) pixel count gives the
  paper's rig. No focal length is sent: Middlebury's depth needs its ``doffs`` term, which the API's
  ``depth = f * B / d`` does not model.

Run ``python -m app demo-examples`` after changing the scenes; the files are committed.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from app.geometry import TeleWideRig

EXAMPLES_DIR = Path(__file__).resolve().parent / "static" / "examples"
STREET_HW = (375, 1242)
STREET_SEED = 0
ZOOM = 2.0


def _write_png(path: Path, rgb: np.ndarray) -> int:
    from PIL import Image

    # Pillow's optimize pass packs these photos about 5 % tighter than OpenCV's level 9.
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, np.uint8), "RGB").save(buf, "PNG", optimize=True)
    path.write_bytes(buf.getvalue())
    return buf.tell()


def _entry(key: str, title: str, caption: str, wide: np.ndarray, tele: np.ndarray, rig: TeleWideRig,
           focal_px: float | None, baseline_m: float | None) -> dict:
    # The page sends zoom only; check here that zoom plus the tele's pixel count give this exact rig.
    derived = TeleWideRig.for_images(wide.shape[:2], tele.shape[:2], ZOOM)
    if derived.tele_rect != rig.tele_rect:
        raise AssertionError(f"{key}: zoom {ZOOM} gives {derived.tele_rect}, the pair was made with "
                             f"{rig.tele_rect}")
    return {"key": key, "title": title, "caption": caption,
            "wide": f"{key}_wide.png", "tele": f"{key}_tele.png", "zoom": ZOOM,
            "tele_rect": list(rig.tele_rect), "wide_size": [wide.shape[1], wide.shape[0]],
            "tele_size": [tele.shape[1], tele.shape[0]], "focal_px": focal_px, "baseline_m": baseline_m}


def build_examples(out_dir: Path = EXAMPLES_DIR) -> list[dict]:
    """Render both pairs, write their PNGs and ``examples.json`` into ``out_dir``; returns the entries."""
    from app.synth import make_sample
    from app.training.datasets import motorcycle_sample

    out_dir.mkdir(parents=True, exist_ok=True)
    street = make_sample(STREET_SEED, "street", hw=STREET_HW, zoom=ZOOM, camera_effects=False)
    moto = motorcycle_sample()
    entries = [
        _entry("street", "Street (rendered)",
               f"Synthetic street scene, {STREET_HW[1]}x{STREET_HW[0]}, 2x tele at the same pixel count",
               street.wide, street.tele, street.rig, float(street.meta["focal_px"]),
               float(street.meta["baseline_m"])),
        _entry("motorcycle", "Motorcycle (Middlebury)",
               "Middlebury 2014 Motorcycle: left view as wide, the right view's centred half-size crop as tele",
               moto.wide, moto.tele, moto.rig, None, None),
    ]
    for e, sample in zip(entries, (street, moto)):
        for which in ("wide", "tele"):
            size = _write_png(out_dir / e[which], getattr(sample, which))
            print(f"{e[which]}: {size // 1024} KiB")
    (out_dir / "examples.json").write_text(json.dumps({"examples": entries}, indent=2) + "\n")
    return entries


def write_examples(out_dir: Path = EXAMPLES_DIR) -> None:
    for e in build_examples(out_dir):
        print(f"{e['key']}: zoom {e['zoom']:g}, tele_rect {e['tele_rect']}")
