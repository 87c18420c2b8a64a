"""Texture sources, flat-image rejection and filtered look-ups."""

from __future__ import annotations

import numpy as np
import pytest

from app.synth.textures import MipPyramid, TextureLibrary, discover_wallpapers, is_textured, remap_points


def test_built_in_library_has_every_role_and_works_without_wallpapers(tmp_path):
    lib = TextureLibrary.default(system=False)
    roles = {s.role for s in lib.sources}
    assert {"asphalt", "brick", "foliage", "object", "scenery"} <= roles
    assert all(k.startswith(("skimage:", "sklearn:")) for k in lib.keys())
    assert discover_wallpapers((tmp_path / "nowhere",)) == ()


def test_discovery_keeps_large_jpegs_only(tmp_path):
    import cv2

    big = np.random.default_rng(0).integers(0, 256, (420, 640, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "photo.jpg"), big)
    cv2.imwrite(str(tmp_path / "icon.jpg"), big[:50, :50])
    cv2.imwrite(str(tmp_path / "graphic.png"), big)
    (tmp_path / "notes.txt").write_text("not an image")
    found = discover_wallpapers((tmp_path,))
    assert [s.key for s in found] == [str(tmp_path / "photo.jpg")] and found[0].role == "scenery"


def test_flat_graphics_are_rejected_and_photos_kept(tmp_path):
    import cv2

    gradient = np.repeat(np.linspace(0, 255, 640, dtype=np.uint8)[None, :, None], 480, 0).repeat(3, 2)
    cv2.imwrite(str(tmp_path / "gradient.jpg"), gradient)
    assert not is_textured(str(tmp_path / "gradient.jpg"))
    assert is_textured("skimage:astronaut")


def test_library_pick_is_deterministic_and_honours_roles():
    lib = TextureLibrary.default(system=False)
    a = [lib.pick(np.random.default_rng(7), "asphalt") for _ in range(3)]
    assert len(set(a)) == 1 and a[0] in ("skimage:gravel", "skimage:moon")
    assert lib.pick(np.random.default_rng(1), "object", exclude="skimage:astronaut") != "skimage:astronaut"


def test_mip_lookup_is_exact_at_texel_centres_and_tiles_by_mirroring():
    img = np.random.default_rng(0).integers(0, 256, (32, 48, 3), dtype=np.uint8)
    pyr = MipPyramid.from_image(img)
    assert [lv.shape[:2] for lv in pyr.levels] == [(32, 48), (16, 24), (8, 12)]
    x, y = np.array([0.0, 5.0, 47.0]), np.array([0.0, 7.0, 31.0])
    got = pyr.sample(x, y, np.ones(3))
    np.testing.assert_allclose(got, img[y.astype(int), x.astype(int)] / 255.0, atol=1e-6)
    # The tiling mirrors: texel 48 + k shows texel 47 - k, also far away.
    far = pyr.sample(np.array([48.0 + 3, 96.0 * 1000 + 5]), np.array([2.0, 2.0]), np.ones(2))
    np.testing.assert_allclose(far, img[[2, 2], [44, 5]] / 255.0, atol=1e-6)
    # A large footprint reads the coarser level.
    coarse = pyr.sample(np.array([10.0]), np.array([10.0]), np.array([2.0]))
    np.testing.assert_allclose(coarse, remap_points(pyr.levels[1], np.array([4.75]), np.array([4.75])), atol=1e-6)


def test_textures_must_be_rgb_uint8():
    with pytest.raises(ValueError):
        MipPyramid.from_image(np.zeros((16, 16), np.uint8))
