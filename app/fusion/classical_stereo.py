"""Classical stereo source: OpenCV StereoSGBM (3-way) in the paper's T convention.

The wide image's tele rectangle is up-sampled to the tele image's pixels (left view) and matched against
the tele image (right view), so matching uses the tele camera's full resolution. Bad matches are removed
by a left-right consistency check (plus SGBM's own uniqueness test and speckle filter), and the tele-pixel
disparity is converted to wide pixels on the wide frame.

The views overlap beyond the tele FOV too. The tele camera is right of the wide one, so a wide pixel at x
with disparity d is seen by the tele at x - d: a near object up to ``max_disparity_wide_px`` right of the
FOV's right edge is in the tele image, and the left view is extended by that band (:func:`right_band_px`;
on the real train split a third of its labelled pixels get a match, 5 % of them wrong, where the surround
estimate was wrong on most). Elsewhere, and where no consistent match exists (e.g. the left strip of the tele
FOV whose match lies left of the tele image), the result is NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from app.errors import InvalidInput
from app.geometry import TeleWideRig, wide_crop_to_tele
from app.geometry.resample import resize_map

SGBM_SCALE = 16  # StereoSGBM returns fixed-point disparities with 4 fractional bits
NORM_MEAN, NORM_STD = 128.0, 40.0  # grey level statistics both views are normalised to


@dataclass(frozen=True)
class SgbmConfig:
    """StereoSGBM settings; sizes in tele pixels unless named otherwise.

    The defaults were chosen on the real train split of ``../shared/realstereo`` (KITTI 2012 streets and
    Middlebury rooms, by the mean of their D1-all through the completion; docs/tuning.md);
    ``max_disparity_wide_px`` is that split's 99.9th percentile inside the tele FOV (KITTI-size images,
    about 1240 px wide). It is a property of the rig and image size, so a deployment should set it for its
    camera (it also sets SGBM's cost: numDisparities grows with it). A pair larger than the service's
    working budget is matched on a smaller working grid (:mod:`app.geometry.working_size`) with the range of
    :meth:`on_work_grid`, which follows the grid's size.

    Attributes:
        max_disparity_wide_px: the largest disparity expected, in wide pixels; numDisparities is this times
            tele_px_per_wide_px, rounded up to a multiple of 16.
        block_size: odd matching window side.
        p1_per_px, p2_per_px: SGBM smoothness penalties per window pixel (P = p * block_size**2).
        uniqueness_ratio: SGBM's margin (percent) of the best cost over the second best.
        speckle_window, speckle_range: SGBM's speckle filter (region size in pixels, disparity range).
        pre_filter_cap: clip of SGBM's x-Sobel pre-filter (1-63).
        lr_max_diff_px: a left disparity is kept when the right view's disparity at its match differs by at
            most this (tele pixels).
        pad: pad both views by numDisparities on each side so columns near the left border are searched
            over the full range; matches that land outside the tele image fail the left-right check.
        photometric: 'meanstd' (normalise each grey image to a common mean/std) or 'hist' (match the left
            view's histogram to the tele's); the tele camera's exposure and white balance differ.
        use_wls: refine with the ximgproc WLS disparity filter (off by default: it blurs thin structures
            and its confidence is 0 in a band along the image borders, which become NaN).
        wls_lambda, wls_sigma: WLS filter parameters.
        match_right_band: also match the band of up to ``max_disparity_wide_px`` wide columns right of the
            tele FOV, whose near objects the tele image sees (module docstring); False matches the FOV only.
        reference_pixels: the picture size (pixels) whose range ``max_disparity_wide_px`` is, for a pair
            matched on a reduced working grid (:meth:`on_work_grid`).
    """

    max_disparity_wide_px: float = 104.0
    block_size: int = 7
    p1_per_px: int = 8
    p2_per_px: int = 96
    uniqueness_ratio: int = 5
    speckle_window: int = 0
    speckle_range: int = 2
    pre_filter_cap: int = 31
    lr_max_diff_px: float = 1.0
    pad: bool = True
    photometric: str = "hist"
    use_wls: bool = False
    wls_lambda: float = 8000.0
    wls_sigma: float = 1.5
    match_right_band: bool = True
    reference_pixels: int = 300_000

    def __post_init__(self) -> None:
        if not (self.max_disparity_wide_px > 0 and self.block_size >= 1 and self.block_size % 2 == 1
                and self.reference_pixels > 0):
            raise InvalidInput(f"invalid SGBM config {self}")
        if self.photometric not in ("meanstd", "hist"):
            raise InvalidInput(f"photometric must be 'meanstd' or 'hist', got {self.photometric!r}")

    def on_work_grid(self, work_hw: tuple[int, int]) -> SgbmConfig:
        """The settings for a pair reduced to a working grid of ``work_hw`` = (h, w): the search range is
        ``max_disparity_wide_px`` times the grid's linear size over a ``reference_pixels`` picture's.

        A disparity is a fraction of the picture's width whatever its resolution. A fixed 104 px let near
        things of a 12-MP photo fall beyond the search; counted on the working grid and scaled this way, a
        close-up at 12 MP (reduced to, say, 816 x 612) and the same scene at 0.3 MP (632 x 474, matched at
        its own size with 104 px) search the same fraction of their width (16 %). A pair at or below the
        working budget keeps ``max_disparity_wide_px`` as tuned."""
        scale = math.sqrt(int(work_hw[0]) * int(work_hw[1]) / self.reference_pixels)
        return replace(self, max_disparity_wide_px=self.max_disparity_wide_px * scale)


def num_disparities(max_disparity_wide_px: float, rig: TeleWideRig) -> int:
    """SGBM's numDisparities: the expected maximum in tele pixels, rounded up to a multiple of 16."""
    return max(16, 16 * math.ceil(max_disparity_wide_px * rig.tele_px_per_wide_px / 16))


def normalise_pair(left_rgb: np.ndarray, right_rgb: np.ndarray, method: str) -> tuple[np.ndarray, np.ndarray]:
    """Grey uint8 versions of the two views with matched photometry.

    'meanstd' maps each to mean 128 and std 40; 'hist' maps the left view's grey histogram onto the
    right's (the tele's). Both remove the exposure/white-balance offset that would bias SAD-like costs.
    """
    gl = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY)
    gr = cv2.cvtColor(right_rgb, cv2.COLOR_RGB2GRAY)
    if method == "hist":
        # on the uint8 grey levels: a stable sort of 8-bit keys is a radix sort (4x faster than on floats);
        # the right view's sorted levels are its histogram's levels repeated (3.4 ms of sorting at 1242x375)
        order = np.argsort(gl.ravel(), kind="stable")
        levels = np.repeat(np.arange(256, dtype=np.uint8), np.bincount(gr.ravel(), minlength=256))
        matched = np.empty(gl.size, np.uint8)
        matched[order] = levels[np.linspace(0, gr.size - 1, gl.size).astype(np.int64)]
        return matched.reshape(gl.shape), gr
    gl, gr = gl.astype(np.float32), gr.astype(np.float32)

    def meanstd(g: np.ndarray) -> np.ndarray:
        z = (g - g.mean()) / max(float(g.std()), 1e-3)
        return np.clip(z * NORM_STD + NORM_MEAN, 0, 255).astype(np.uint8)

    return meanstd(gl), meanstd(gr)


def _matchers(config: SgbmConfig, ndisp: int) -> tuple[cv2.StereoSGBM, cv2.StereoMatcher]:
    bs = config.block_size
    left = cv2.StereoSGBM.create(
        minDisparity=0, numDisparities=ndisp, blockSize=bs,
        P1=config.p1_per_px * bs * bs, P2=config.p2_per_px * bs * bs,
        disp12MaxDiff=-1,  # our own left-right check below, with sub-pixel tolerance
        preFilterCap=config.pre_filter_cap, uniquenessRatio=config.uniqueness_ratio,
        speckleWindowSize=config.speckle_window, speckleRange=config.speckle_range,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    return left, cv2.ximgproc.createRightMatcher(left)


def lr_consistency(disp_left: np.ndarray, disp_right: np.ndarray) -> np.ndarray:
    """|d_L(x) - d_R(x - d_L(x))| per left pixel (tele px); inf where the match leaves the image or either
    view has no disparity.

    Args:
        disp_left: (h, w) float, left-view disparities >= 0, NaN = invalid.
        disp_right: (h, w) float, right-view disparities as positive numbers, NaN = invalid.
    """
    h, w = disp_left.shape
    xs = np.arange(w)[None, :] - np.nan_to_num(disp_left, nan=-1e6)
    xr = np.rint(xs).astype(np.int64)
    inside = np.isfinite(disp_left) & (xr >= 0) & (xr < w)
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    dr = disp_right[rows, np.clip(xr, 0, w - 1)]
    diff = np.abs(disp_left - dr)
    return np.where(inside & np.isfinite(diff), diff, np.inf)


def sgbm_tele(left: np.ndarray, right: np.ndarray, ndisp: int,
              config: SgbmConfig) -> tuple[np.ndarray, np.ndarray]:
    """SGBM on a grey pair of the same size with the left-right check.

    Returns:
        (disparity float32 (h, w) in the pair's pixels, NaN where rejected;
         confidence float32 (h, w) in [0, 1], 0 where rejected).
    """
    matcher, right_matcher = _matchers(config, ndisp)
    pad = ndisp if config.pad else 0
    lp = cv2.copyMakeBorder(left, 0, 0, pad, pad, cv2.BORDER_REPLICATE)
    rp = cv2.copyMakeBorder(right, 0, 0, pad, pad, cv2.BORDER_REPLICATE)
    raw_l = matcher.compute(lp, rp)
    raw_r = right_matcher.compute(rp, lp)
    crop = slice(pad, pad + left.shape[1])
    d_l = raw_l[:, crop].astype(np.float32) / SGBM_SCALE
    d_r = -raw_r[:, crop].astype(np.float32) / SGBM_SCALE  # the right matcher reports negative disparities
    d_l[raw_l[:, crop] < 0] = np.nan
    d_r[raw_r[:, crop] <= (right_matcher.getMinDisparity() - 1) * SGBM_SCALE] = np.nan
    if config.use_wls:
        return _wls_refine(matcher, raw_l, raw_r, lp, crop, config)
    diff = lr_consistency(d_l, d_r)
    keep = diff <= config.lr_max_diff_px
    # consistent within tolerance -> confidence in [exp(-1), 1], decaying with the left-right disagreement
    conf = np.where(keep, np.exp(-(diff / max(config.lr_max_diff_px, 1e-3)) ** 2), 0)
    return np.where(keep, d_l, np.nan).astype(np.float32), conf.astype(np.float32)


def _wls_refine(matcher: cv2.StereoSGBM, raw_l: np.ndarray, raw_r: np.ndarray, guide: np.ndarray, crop: slice,
                config: SgbmConfig) -> tuple[np.ndarray, np.ndarray]:
    """The ximgproc WLS filter over SGBM's raw left/right outputs (padded), guided by the left view.

    WLS does its own left-right check and returns a confidence map (0-255); pixels it gives confidence 0
    become NaN. Returns (disparity, confidence) cropped to the unpadded columns, as :func:`sgbm_tele`.
    """
    wls = cv2.ximgproc.createDisparityWLSFilter(matcher)
    wls.setLambda(config.wls_lambda)
    wls.setSigmaColor(config.wls_sigma)
    filtered = wls.filter(raw_l, guide, disparity_map_right=raw_r)[:, crop].astype(np.float32) / SGBM_SCALE
    conf = wls.getConfidenceMap()[:, crop].astype(np.float32) / 255.0
    keep = (conf > 0) & (filtered >= 0)
    return np.where(keep, filtered, np.nan).astype(np.float32), np.where(keep, conf, 0).astype(np.float32)


def right_band_px(config: SgbmConfig, rig: TeleWideRig) -> int:
    """How many wide columns right of the tele FOV the matching covers (0 when it matches the FOV only or
    the FOV touches the image's right edge)."""
    if not config.match_right_band:
        return 0
    return int(min(rig.wide_hw[1] - rig.tele_rect[2], math.ceil(config.max_disparity_wide_px)))


def stereo_region(config: SgbmConfig, rig: TeleWideRig) -> np.ndarray:
    """(H, W) bool: where :func:`classical_stereo` can give a value -- the tele FOV and the band right of it."""
    x0, y0, x1, y1 = rig.tele_rect
    mask = np.zeros(rig.wide_hw, bool)
    mask[y0:y1, x0:x1 + right_band_px(config, rig)] = True
    return mask


def _left_view(wide: np.ndarray, rig: TeleWideRig, band: int) -> tuple[np.ndarray, float]:
    """The wide image's tele rectangle, extended by ``band`` columns to the right, at the tele image's pixel
    size; and the horizontal scale it was resized with (tele px per wide px). That scale is the rig's
    exactly without a band; with one, the band's tele width is rounded to whole pixels and it differs
    slightly, which :func:`classical_stereo` corrects."""
    if band == 0:
        return wide_crop_to_tele(wide, rig), rig.tele_px_per_wide_px
    x0, y0, x1, y1 = rig.tele_rect
    th, tw = rig.tele_hw
    width = tw + round(band * rig.tele_px_per_wide_px)
    interp = cv2.INTER_CUBIC if rig.tele_px_per_wide_px > 1 else cv2.INTER_AREA
    return cv2.resize(wide[y0:y1, x0:x1 + band], (width, th), interpolation=interp), width / (x1 - x0 + band)


def classical_stereo(wide: np.ndarray, tele: np.ndarray, rig: TeleWideRig,
                     config: SgbmConfig = SgbmConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Disparity from a wide/tele pair with SGBM in the T convention, in the tele FOV and the band right of it.

    Args:
        wide: (H, W, 3) uint8 RGB wide (left) image, (H, W) = rig.wide_hw.
        tele: (h, w, 3) uint8 RGB tele (right) image, (h, w) = rig.tele_hw.
        rig: the tele-wide rig.
    Returns:
        (disparity float32 (H, W) in wide pixels, NaN outside :func:`stereo_region` and where unmatched;
         confidence float32 (H, W) in [0, 1], 0 where the disparity is NaN).
    """
    for name, img, hw in (("wide", wide, rig.wide_hw), ("tele", tele, rig.tele_hw)):
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[:2] != tuple(hw) or img.shape[2] != 3:
            raise InvalidInput(f"{name} image must be uint8 {tuple(hw)}x3, got {img.dtype} {img.shape}")
    band = right_band_px(config, rig)
    left_rgb, scale_x = _left_view(wide, rig, band)
    left, right = normalise_pair(left_rgb, tele, config.photometric)
    tw = right.shape[1]
    # the tele image ends where the band begins: its columns are padded to the left view's width, and a
    # match that lands in the padding is dropped below
    right = cv2.copyMakeBorder(right, 0, 0, 0, left.shape[1] - tw, cv2.BORDER_REPLICATE)
    disp_tele, conf_tele = sgbm_tele(left, right, num_disparities(config.max_disparity_wide_px, rig), config)
    if band:
        u = np.arange(left.shape[1], dtype=np.float32)[None, :]
        # left column u shows wide x = x0 + (u + 0.5) / scale_x - 0.5, the tele samples at the rig's scale
        # s: the measured disparity holds (u + 0.5) * (1 - s / scale_x) tele px that are not parallax
        disp_tele = disp_tele - (u + 0.5) * np.float32(1 - rig.tele_px_per_wide_px / scale_x)
        in_tele = u - disp_tele < tw - 0.5
        disp_tele = np.where(in_tele, disp_tele, np.nan).astype(np.float32)
        conf_tele = np.where(in_tele, conf_tele, 0).astype(np.float32)
    return _to_wide(disp_tele, conf_tele, rig, band)


def _to_wide(disp_tele: np.ndarray, conf_tele: np.ndarray, rig: TeleWideRig,
             band: int) -> tuple[np.ndarray, np.ndarray]:
    """Tele-grid disparity (tele px) and confidence as wide-frame maps over the tele rectangle and its band,
    resampled validity-weighted so holes do not smear; the disparity in wide px."""
    x0, y0, x1, y1 = rig.tele_rect
    hw = (y1 - y0, x1 - x0 + band)
    disp = np.full(rig.wide_hw, np.nan, np.float32)
    disp[y0:y1, x0:x1 + band] = resize_map(disp_tele / np.float32(rig.tele_px_per_wide_px), hw)
    conf = np.zeros(rig.wide_hw, np.float32)
    conf[y0:y1, x0:x1 + band] = np.nan_to_num(resize_map(np.where(conf_tele > 0, conf_tele, np.nan), hw))
    return disp, np.where(np.isfinite(disp), np.clip(conf, 0, 1), 0).astype(np.float32)
