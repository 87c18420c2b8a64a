"""Synthetic tele-wide scenes with exact ground truth.

Two rectified pinhole cameras (wide on the left, tele on the right at the rig's zoom, same pixel count
by default) render planar scenes -- streets, rooms, and real photos cut into layers -- by exact
ray-plane intersection with a z-buffer. The tele view is rendered natively at its own focal length,
so it carries real extra detail. GT is the wide view's disparity d = f B / z in wide pixels (NaN for
sky) and the mask of wide pixels the right camera cannot see.

    from app.synth import make_sample, split_seeds
    s = make_sample(split_seeds("train", 1)[0], "street", hw=(192, 640))
"""

from app.synth.cache import read_cached, write_cache
from app.synth.generate import FAMILIES, family_for_seed, make_sample, split_seeds
from app.synth.sample import TeleWideSample

__all__ = ["FAMILIES", "TeleWideSample", "family_for_seed", "make_sample", "read_cached", "split_seeds",
           "write_cache"]
