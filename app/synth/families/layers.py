"""Layers: a real photograph cut into planar layers along its own segment boundaries, after "learning
stereo from single images" (Watson et al., 2020); the size defaults to 375 x 1242.

The photo is segmented (Felzenszwalb, or SLIC superpixels for smooth photos); each segment becomes a plane through the wide camera's rays at
its pixels, so the wide view is the photo itself. Depths follow the usual ground heuristic: a horizon
row is drawn, wide segments low in the image lie on a slanted ground plane, other segments stand
upright where their bottom meets the ground (higher in the image = farther), segments above the
horizon are far background. A layer continues behind every nearer layer, where it shows a second
photo colour-matched to it, so the tele view, seen from the right, finds plausible texture in the
disoccluded areas instead of holes.

Camera: f = 0.8 W; the baseline is chosen per sample so that the largest disparity is 5-15 % of the
width (62-186 px at 1242 px, 32-96 px at 640 px).
"""

from __future__ import annotations

import cv2
import numpy as np
from skimage.segmentation import felzenszwalb, slic

from app.synth.materials import LayerMaterial
from app.synth.scene import Scene
from app.synth.surfaces import RankDomain, RectDomain, Surface, layer
from app.synth.textures import MipPyramid, TextureLibrary, load_photo, load_scene_photo

DEFAULT_HW = (375, 1242)
FOCAL_PER_WIDTH = 0.8
MAX_LAYERS = 32
_SEGMENT_WIDTH = 256  # segmentation runs on a copy this wide: fast, and coarse layers are the point
_CAMERA_HEIGHT = 1.5  # of the virtual ground model; only ratios matter since the baseline is rescaled


def _crop(rng, photo: np.ndarray, hw: tuple[int, int], zoom: float = 2.0) -> np.ndarray:
    """A random crop with the wide image's aspect, resized to up to ``zoom`` texels per wide pixel
    (fewer when the photo has fewer pixels: the tele then shows what the photo has)."""
    H, W = hw
    ph, pw = photo.shape[:2]
    scale = rng.uniform(0.7, 1.0) * min(ph / H, pw / W)
    ch, cw = max(8, int(H * scale)), max(8, int(W * scale))
    y0, x0 = int(rng.integers(0, ph - ch + 1)), int(rng.integers(0, pw - cw + 1))
    crop = photo[y0:y0 + ch, x0:x0 + cw]
    s = float(np.clip(cw / W, 1.0, zoom))
    size = (max(8, round(W * s)), max(8, round(H * s)))
    interp = cv2.INTER_AREA if size[0] < cw else cv2.INTER_LINEAR
    return cv2.resize(crop, size, interpolation=interp)


def _segments(rng, image: np.ndarray, grid_hw: tuple[int, int]) -> np.ndarray:
    """(h, w) = ``grid_hw`` int32 labels 0..n-1 (n <= MAX_LAYERS) along the image's own boundaries.

    Segmentation runs on a small copy; the labels are brought to the wide image's size through their
    smoothly resized one-hot maps, so boundaries come out smooth rather than as enlarged staircases,
    and from there to the (up to 2x finer) grid by nearest neighbour, which is far cheaper than
    resizing a one-hot stack at the grid's size.
    """
    H, W = image.shape[:2]
    f = min(1.0, _SEGMENT_WIDTH / W)
    small = cv2.resize(image, (max(8, round(W * f)), max(8, round(H * f))), interpolation=cv2.INTER_AREA)
    area = small.shape[0] * small.shape[1]
    seg = felzenszwalb(small, scale=float(rng.uniform(150, 800)), sigma=0.8,
                       min_size=int(area / rng.uniform(10, MAX_LAYERS)))
    if seg.max() < 3:  # smooth photos give felzenszwalb little to cut: fall back to superpixels
        seg = slic(small, n_segments=int(rng.integers(8, MAX_LAYERS)), compactness=float(rng.uniform(5, 20)),
                   start_label=0)
    _, seg = np.unique(seg, return_inverse=True)
    seg = seg.reshape(small.shape[:2])
    n = int(seg.max()) + 1
    onehot = (seg[..., None] == np.arange(n)).astype(np.float32)
    wide = cv2.resize(onehot, (W, H), interpolation=cv2.INTER_LINEAR).reshape(H, W, n).argmax(axis=2)
    labels = cv2.resize(wide.astype(np.int32), grid_hw[::-1], interpolation=cv2.INTER_NEAREST)
    _, labels = np.unique(labels, return_inverse=True)  # a thin segment may vanish on the way
    return labels.reshape(grid_hw).astype(np.int32)


def _layer_planes(rng, labels: np.ndarray, focal: float, n: int) -> list[np.ndarray]:
    """Per segment 0..n-1 the inverse-depth plane l (3,) with 1/z = l . (u, v, 1), in 1/m, from the
    segments' wide-pixel ``labels`` (H, W)."""
    H, W = labels.shape
    horizon = rng.uniform(0.2, 0.6) * H
    ground = np.array([0.0, 1.0, -horizon]) / (focal * _CAMERA_HEIGHT)  # 1/z of the ground plane
    far = (2.0 / (focal * _CAMERA_HEIGHT)) * rng.uniform(0.3, 1.0)  # beyond ground 2 px under the horizon
    planes = []
    for k in range(n):
        ys, xs = np.nonzero(labels == k)
        bottom = np.percentile(ys, 97)
        width = xs.max() - xs.min() + 1
        if bottom <= horizon + 2:
            inv = far * rng.uniform(0.3, 3.0)
            plane = np.array([0.0, 0.0, inv])
        elif (width > 0.35 * W and ys.min() > horizon + 2 and ys.mean() > horizon + 0.25 * (H - horizon)
              and rng.random() < 0.8):
            plane = ground * rng.uniform(0.85, 1.15)
        else:
            inv = max(float(ground @ [0, bottom, 1]), far) * rng.uniform(0.8, 1.25)
            plane = np.array([0.0, 0.0, inv])
            if rng.random() < 0.35:  # slanted about a vertical axis: up to +-30 % across the segment
                a = inv * rng.uniform(-0.3, 0.3) / max(width, 1)
                xm = xs.mean()
                plane = np.array([a, 0.0, inv - a * xm])
        # Keep 1/z positive over the whole image (plus a margin) so the layer never folds behind the
        # camera: fall back to its mean inverse depth.
        corners = np.array([[-W, -H, 1], [2 * W, -H, 1], [-W, 2 * H, 1], [2 * W, 2 * H, 1]], float)
        own = plane @ np.stack([xs.mean(), ys.mean(), 1.0])
        if plane[1] == 0 and (corners @ plane).min() <= 0.05 * own:
            plane = np.array([0.0, 0.0, max(own, far)])
        planes.append(plane)
    return planes


def _colour_stats(img: np.ndarray, labels: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    flat = labels.ravel()
    count = np.maximum(np.bincount(flat, minlength=n), 1)[:, None].astype(np.float64)
    px = img.reshape(-1, 3).astype(np.float64) / 255.0
    mean = np.stack([np.bincount(flat, px[:, c], n) for c in range(3)], 1) / count
    sq = np.stack([np.bincount(flat, px[:, c] ** 2, n) for c in range(3)], 1) / count
    return mean, np.sqrt(np.maximum(sq - mean ** 2, 1e-6))


def build(rng: np.random.Generator, hw: tuple[int, int], library: TextureLibrary) -> Scene:
    H, W = hw
    focal = FOCAL_PER_WIDTH * W
    cx, cy = (W - 1) / 2, (H - 1) / 2
    key = library.pick(rng, "scenery", "object")
    fill_key = library.pick(rng, exclude=key)
    tex = _crop(rng, load_scene_photo(key), hw)
    # The fill only shows in disoccluded slivers: the smaller texture copy is detailed enough.
    fill = cv2.resize(_crop(rng, load_photo(fill_key), hw), tex.shape[1::-1], interpolation=cv2.INTER_LINEAR)
    # The label grid is the texture's: (sx, sy) cells per wide pixel.
    grid_hw = tex.shape[:2]
    scale = (grid_hw[1] / W, grid_hw[0] / H)
    wide_res = cv2.resize(tex, (W, H), interpolation=cv2.INTER_AREA)
    grid_labels = _segments(rng, wide_res, grid_hw)
    probe = RankDomain(grid_labels, 0, (-0.5, -0.5, W - 0.5, H - 0.5), scale)
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float64)
    _, ci, ri = probe.cells(uu, vv)
    labels = grid_labels[ri, ci]  # the segment each wide pixel centre lies in
    present = np.zeros(int(grid_labels.max()) + 1, bool)
    present[labels] = True
    if not present.all():
        # Slivers between wide pixel centres have no depth cue of their own: they join the segment of
        # the wide pixel they lie in.
        wr = np.minimum(((np.arange(grid_hw[0]) + 0.5) / scale[1]).astype(int), H - 1)
        wc = np.minimum(((np.arange(grid_hw[1]) + 0.5) / scale[0]).astype(int), W - 1)
        grid_labels = np.where(present[grid_labels], grid_labels, labels[wr[:, None], wc[None, :]])
        _, grid_labels = np.unique(grid_labels, return_inverse=True)
        grid_labels = grid_labels.reshape(grid_hw).astype(np.int32)
        labels = grid_labels[ri, ci]
    n = int(grid_labels.max()) + 1
    planes = _layer_planes(rng, labels, focal, n)

    # Depth order by each segment's median inverse depth; rank 0 is the farthest.
    own_inv = np.zeros((H, W))
    med = np.zeros(n)
    for k, plane in enumerate(planes):
        m = labels == k
        own_inv[m] = plane[0] * uu[m] + plane[1] * vv[m] + plane[2]
        med[k] = np.median(own_inv[m])
    rank = np.empty(n, np.int32)
    rank[np.argsort(med, kind="stable")] = np.arange(n)
    rank_map = rank[grid_labels]

    mean_k, std_k = _colour_stats(wide_res, labels, n)
    f_mean, f_std = cv2.meanStdDev(cv2.resize(fill, (W, H), interpolation=cv2.INTER_AREA))
    f_mean, f_std = f_mean.ravel() / 255.0, f_std.ravel() / 255.0 + 1e-6
    photo_pyr, fill_pyr = MipPyramid.from_image(tex), MipPyramid.from_image(fill)
    surfaces: list[Surface] = []
    # Nearest first: later, farther layers then fail the depth test early in most pixels.
    for k in np.argsort(-rank, kind="stable"):
        covered = rank_map >= rank[k]
        rows, cols = np.nonzero(covered.any(1))[0], np.nonzero(covered.any(0))[0]
        bbox = (cols[0] / scale[0] - 0.5, rows[0] / scale[1] - 0.5, (cols[-1] + 1) / scale[0] - 0.5,
                (rows[-1] + 1) / scale[1] - 0.5)
        domain = RankDomain(rank_map, int(rank[k]), bbox, scale)
        gain = np.clip(std_k[k] / f_std, 0.3, 3.0)
        mat = LayerMaterial(photo_pyr, fill_pyr, domain, grid_labels, int(k), gain.astype(np.float32),
                            (mean_k[k] - f_mean * gain).astype(np.float32))
        surfaces.append(layer(planes[k], focal, cx, cy, domain, mat))
    # A backstop behind everything, showing only the fill photo: fills what no layer covers in the
    # other views (rays past the image border, or gaps behind slanted layers).
    back_inv = float(own_inv.min()) * 0.5
    back_mat = LayerMaterial(photo_pyr, fill_pyr, probe, grid_labels, -1, np.ones(3, np.float32),
                             np.zeros(3, np.float32))
    everything = RectDomain(-float(W), 2.0 * W, -float(H), 2.0 * H)
    surfaces.append(layer(np.array([0.0, 0.0, back_inv]), focal, cx, cy, everything, back_mat))

    target = rng.uniform(0.05, 0.15) * W
    baseline = target / (focal * float(own_inv.max()))
    return Scene(surfaces, focal, baseline, None, None, None, meta={"photo": key, "fill": fill_key, "layers": n})
