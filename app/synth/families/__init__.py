"""Scene families: each builds a random :class:`~app.synth.scene.Scene` from a generator.

A family fixes its default image size and picks its camera so that disparities look like the real
dataset it stands in for, with the focal length proportional to the image width (so disparities
scale with the width).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from app.synth.families import indoor, layers, street
from app.synth.scene import Scene
from app.synth.textures import TextureLibrary


@dataclass(frozen=True)
class FamilySpec:
    """``build(rng, hw, library) -> Scene``; ``default_hw`` is (H, W) in wide pixels."""

    name: str
    default_hw: tuple[int, int]
    build: Callable[[np.random.Generator, tuple[int, int], TextureLibrary], Scene]
    description: str


FAMILY_SPECS: dict[str, FamilySpec] = {
    "street": FamilySpec("street", street.DEFAULT_HW, street.build, street.__doc__.splitlines()[0]),
    "indoor": FamilySpec("indoor", indoor.DEFAULT_HW, indoor.build, indoor.__doc__.splitlines()[0]),
    "layers": FamilySpec("layers", layers.DEFAULT_HW, layers.build, layers.__doc__.splitlines()[0]),
}
