"""A visual check on real photographs, to look at each time a model changes (the surround issue, item 5).

Real tele-wide pairs with ground truth are few (Motorcycle), and Motorcycle is for measuring only. So this
check uses real photographs with **no ground truth**, and nothing here is scored: it renders, for each photo,
the wide image and the full-FOV disparity of each fusion mode side by side, and you look at them. Good signs:
the ground getting nearer towards the bottom, sky and far background far, objects standing out as wholes,
no seam along the tele rectangle.

* **Photos.** Scene-like photos that ship in scikit-image / scikit-learn, then the JPEG wallpapers found under
  ``/usr/share/backgrounds`` (Debian's ``*-wallpapers`` packages; a machine without them has only the
  built-ins). They are also texture sources of the synthetic "layers" family, so a model has seen their
  colours, never their depth -- there is none.
* **The tele view.** A single photograph has no second view, so the tele image is rendered from the photo cut
  into planar layers (:mod:`app.synth.families.layers`): the wide image is the photo itself (plus the sensor
  model), the centre's stereo sees plausible parallax, and everything outside the tele FOV must be inferred
  from the real photo -- which is what this check is about.
* **Dev and held-out halves.** In a fixed order, even positions are ``dev`` (look at them while developing) and
  odd positions ``held-out`` (look once, before shipping), so judgement is not tuned to the same pictures.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.formats import colorize
from app.inference.modes import StereoSource
from app.inference.pipeline import Pipeline, PipelineRequest
from app.synth import make_sample
from app.synth.sample import TeleWideSample
from app.synth.textures import TextureLibrary, TextureSource, discover_wallpapers, is_textured

# Built-in photos of scenes (the microscopy, astronomy and flat grey images of skimage.data are left out).
BUILTIN_PHOTOS = ("sklearn:china.jpg", "sklearn:flower.jpg", "skimage:rocket", "skimage:astronaut",
                  "skimage:coffee", "skimage:chelsea")
SPLITS = ("dev", "held-out")
CHECK_HW = (360, 960)
# (mode, stereo) columns after the wide image; a column whose models are missing is left out.
COLUMNS = (("prop", "classical"), ("rgbd", "classical"), ("full", "classical"), ("side", "learned"),
           ("full", "learned"))
# Fill textures for disoccluded layer areas (see the layers family); never the photo under check.
_FILL_KEY = "skimage:gravel"


@dataclass(frozen=True)
class CheckPhoto:
    key: str
    split: str


def check_photos(wallpapers: bool = True, per_split: int = 8) -> list[CheckPhoto]:
    """The check photos with their splits (see the module doc): the built-ins, then the wallpapers in sorted
    order, alternating between the splits, at most ``per_split`` each. Flat graphics (gradients, logos) are
    left out (:func:`app.synth.textures.is_textured`): they carry no depth cue to look at."""
    found = tuple(s.key for s in (discover_wallpapers() if wallpapers else ()))
    keys = [k for k in BUILTIN_PHOTOS + found if is_textured(k)]
    photos = [CheckPhoto(k, SPLITS[i % 2]) for i, k in enumerate(keys)]
    return [p for split in SPLITS for p in [q for q in photos if q.split == split][:per_split]]


def check_sample(photo: CheckPhoto, hw: tuple[int, int] = CHECK_HW) -> TeleWideSample:
    """The tele-wide pair of a photo: the photo as the wide view, the tele rendered from its layers."""
    library = TextureLibrary((TextureSource(photo.key, "scenery"), TextureSource(_FILL_KEY, "asphalt")))
    return make_sample(zlib.crc32(photo.key.encode()), "layers", hw, library=library)


def _label(tile: np.ndarray, text: str) -> np.ndarray:
    tile = tile.copy()
    for colour, width in (((0, 0, 0), 4), ((255, 255, 255), 1)):
        cv2.putText(tile, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, colour, width + 1, cv2.LINE_AA)
    return tile


def render_row(pipeline: Pipeline, sample: TeleWideSample, name: str) -> np.ndarray:
    """wide (tele FOV outlined) | one disparity picture per available column, one colour scale per row."""
    wide = sample.wide.copy()
    x0, y0, x1, y1 = sample.rig.tele_rect
    cv2.rectangle(wide, (x0, y0), (x1 - 1, y1 - 1), (255, 255, 0), 2)
    maps = {}
    for mode, stereo in COLUMNS:
        source = StereoSource(stereo)
        if pipeline.availability(mode, source)[0]:
            maps[f"{mode}/{stereo}"] = pipeline.run(PipelineRequest(sample.wide, sample.tele, sample.rig, mode,
                                                                    source)).disparity
    ref = maps.get("prop/classical", next(iter(maps.values())))
    lo, hi = np.nanpercentile(ref, [1, 99])
    tiles = [_label(wide, name)] + [_label(colorize(d, lo, hi), label) for label, d in maps.items()]
    return np.concatenate(tiles, axis=1)


def write_check(pipeline: Pipeline, out: Path, split: str = "dev", width: int = 2400,
                wallpapers: bool = True) -> list[str]:
    """Render the photos of ``split`` into one contact sheet (JPEG or PNG by suffix); returns their keys."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    photos = [p for p in check_photos(wallpapers) if p.split == split]
    rows = [render_row(pipeline, check_sample(p), Path(p.key.split(":")[-1]).stem[:28]) for p in photos]
    width = min(width, max(r.shape[1] for r in rows))
    rows = [cv2.resize(r, (width, round(r.shape[0] * width / r.shape[1])), interpolation=cv2.INTER_AREA) for r in rows]
    sheet = np.concatenate(rows, axis=0)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {out}")
    return [p.key for p in photos]
