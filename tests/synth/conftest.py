"""Synthetic-scene tests render with the built-in photos only, whatever wallpapers this machine has:
results are then the same on every machine (CI has no wallpapers) and no test waits for wallpapers to
decode. Wallpaper discovery itself is tested in test_synth_textures.py."""

from __future__ import annotations

import pytest

from app.synth.textures import TextureLibrary


@pytest.fixture(autouse=True)
def builtin_textures_only(monkeypatch):
    builtin = TextureLibrary.default(system=False)
    monkeypatch.setattr(TextureLibrary, "default", classmethod(lambda cls, system=True: builtin))
    return builtin
