"""Pure geometry of a tele-wide rig: where the tele FOV lies (``rig``; its map at infinity and the
rectifying warps, ``tele_mapping``; its estimate from the two images, ``rig_estimation``), the paper's two
input conventions, disparity/depth conversion and exact pad/unpad. Everything here is numpy, OpenCV or
torch arithmetic, no I/O."""

from app.geometry.rig import TeleWideRig, RigError
from app.geometry.depth import disparity_to_depth_m, depth_m_to_disparity
from app.geometry.padding import InputPadder

__all__ = ["TeleWideRig", "RigError", "disparity_to_depth_m", "depth_m_to_disparity", "InputPadder"]
from app.geometry.conventions import tele_disparity_to_wide, tele_to_wide_frame, wide_crop_to_tele

__all__ += ["tele_disparity_to_wide", "tele_to_wide_frame", "wide_crop_to_tele"]
