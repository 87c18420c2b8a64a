"""Bokeh rendering from an image and its disparity map: the thin-lens circle of confusion (lens), linear
light and highlights (tone), the focus checks and the paper's focus post-processing (focus), and the
layered renderer (bokeh)."""

from app.render.bokeh import (DEFAULT_MAX_RADIUS, DEFAULT_STRENGTH, HIGHLIGHT_BOOST_LIMIT, MAX_RADIUS_LIMIT,
                              render_bokeh)
from app.render.focus import postprocess_for_focus

__all__ = ["render_bokeh", "postprocess_for_focus", "DEFAULT_STRENGTH", "DEFAULT_MAX_RADIUS",
           "MAX_RADIUS_LIMIT", "HIGHLIGHT_BOOST_LIMIT"]
