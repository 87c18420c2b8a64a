"""Decision selection takes each region from the right source."""

import numpy as np
import pytest

from app.errors import InvalidInput
from app.fusion.decision import Source, decision_select
from app.geometry import TeleWideRig

RIG = TeleWideRig.centred((16, 24), 2.0)


def test_centre_inside_surround_outside_with_fallback():
    centre = np.full(RIG.wide_hw, 10.0, np.float32)  # also has values outside the FOV: must be ignored
    surround = np.full(RIG.wide_hw, 3.0, np.float32)
    y, x = RIG.tele_rect[1] + 1, RIG.tele_rect[0] + 1
    centre[y, x] = np.nan        # a stereo hole inside the FOV -> surround value
    centre[y, x + 1] = np.nan
    surround[y, x + 1] = np.nan  # a hole in both -> NaN
    merged, source = decision_select(centre, surround, RIG)
    tele = RIG.tele_mask()
    hole = np.zeros_like(tele)
    hole[y, x:x + 2] = True
    assert np.all(merged[tele & ~hole] == 10.0) and np.all(source[tele & ~hole] == Source.centre)
    assert np.all(merged[~tele] == 3.0) and np.all(source[~tele] == Source.surround)
    assert merged[y, x] == 3.0 and source[y, x] == Source.surround
    assert np.isnan(merged[y, x + 1]) and source[y, x + 1] == Source.none
    assert merged.dtype == np.float32 and source.dtype == np.uint8


def test_wrong_shape_is_refused():
    with pytest.raises(InvalidInput):
        decision_select(np.zeros((16, 23)), np.zeros(RIG.wide_hw), RIG)
