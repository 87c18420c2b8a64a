"""Where is the tele? The tele-to-wide map of a rig, estimated from one wide/tele pair (``rig=auto``).

Model and assumptions (docs/rig.md has the long form):

* The pair is **rectified**: the baseline is horizontal, so a scene point's tele position differs from
  where the map at infinity sends it only *horizontally*, by its disparity (``app.geometry.tele_mapping``):
  ``x_wide = H_x(u, v) + d`` and ``y_wide = H_y(u, v)`` exactly, for every depth.
* The tele differs from the nominal rig by a **similarity**: a zoom that is not exactly the nominal one
  (module tolerance, autofocus), a roll of a fraction of a degree and an offset of a few pixels.
* Hence the **vertical coordinate carries no parallax**, and ``y = a (u - uc) + b (v - vc) + cy`` with
  ``a = s sin(theta)``, ``b = s cos(theta)`` is linear in (a, b, cy): scale, roll and vertical offset are
  fitted from the matches' y coordinates alone, by RANSAC and least squares, whatever the scene's depth.
* The **horizontal offset at infinity is not observable** from one pair: moving the tele right by t px
  moves every disparity by -t px and explains the matches equally well. It is taken from the client
  (``tele_x0``, the rectangle's left edge at infinity, or the centre of a ``tele_rect`` it passes, e.g. a
  saved per-device calibration), else from the nominal centred rig. The scene overrides it only where it
  *proves* it wrong: disparities cannot be negative, so a cluster of matches that would need one is the
  far scene seen with a wrong offset, and the tele is moved left until that cluster sits at disparity 0
  (:func:`_infinity_shift_px`). A tele too far right looks like a nearer scene and is not detectable.
* A homography whose rows add keystone about the tele centre (small tele pitch and yaw) is fitted the
  same way, from y alone, and chosen only when it fits clearly better (an F test) and moves a corner row
  by a pixel and a half; its x row follows its y row as a small rotation's does, because the x row's own
  terms are not observable under parallax either.

Features are ORB (or SIFT) keypoints matched tele -> wide with a ratio test, inside a window that the
nominal rig and the search ranges allow, then re-matched inside a narrow window around the first fit;
the rows are then measured to a tenth of a pixel by correlating small patches (:func:`_refine_subpixel`).
The estimate is refused (:class:`~app.geometry.errors.RigUnreliable`, via :func:`require_reliable`) when it
is not determined well enough to put the rows right: too few features or consistent matches (textureless
or repetitive images), matched points that do not look alike up close (unrelated images), a residual
above ``max_residual_px``, matches spanning too little of the tele, or a predicted 1-sigma error of the
rectangle's top/bottom edges, scale or roll above the limits. Never a silent guess.
"""

from app.geometry.rig_estimate import RigEstimate
from app.geometry.rig_estimation.config import DETECTORS, RigEstimationConfig
from app.geometry.rig_estimation.estimate import estimate_rig
from app.geometry.rig_estimation.resolve import RIG_MODES, ResolvedRig, auto_rig, resolve_rig
from app.geometry.rig_estimation.verification import require_reliable

__all__ = ["DETECTORS", "RIG_MODES", "ResolvedRig", "RigEstimate", "RigEstimationConfig", "auto_rig",
           "estimate_rig", "require_reliable", "resolve_rig"]
