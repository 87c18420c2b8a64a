"""Pure geometry of a tele-wide rig: where the tele FOV lies (``rig``; the map at infinity as a matrix,
``homography``; the maps of a rig and the rectifying warps, ``tele_mapping``; its estimate from the two
images, ``rig_estimate`` and the package ``rig_estimation``; the rig's errors, ``errors``), the paper's two
input conventions, disparity/depth conversion and exact pad/unpad. Everything here is numpy, OpenCV or
torch arithmetic, no I/O."""

from typing import Any

from app.geometry.errors import RigError
from app.geometry.rig import TeleWideRig
from app.geometry.depth import disparity_to_depth_m, depth_m_to_disparity

__all__ = ["TeleWideRig", "RigError", "disparity_to_depth_m", "depth_m_to_disparity", "InputPadder"]
from app.geometry.conventions import tele_disparity_to_wide, tele_to_wide_frame, wide_crop_to_tele

__all__ += ["tele_disparity_to_wide", "tele_to_wide_frame", "wide_crop_to_tele"]


def __getattr__(name: str) -> Any:
    # InputPadder pads torch tensors. Imported on first use, so that the web process, which needs the rig
    # but runs no network, does not import torch (seconds of start-up, and its memory) for it.
    if name == "InputPadder":
        from app.geometry.padding import InputPadder

        return InputPadder
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
