"""The row fill, the baseline: the nearest valid value in the row."""

import numpy as np

from app.fusion.completion import row_fill
from app.geometry import TeleWideRig


def test_row_fill_hand_case():
    rig = TeleWideRig.from_rect((9, 10), (3, 3, 7, 7), (4, 4))
    centre = np.full((9, 10), np.nan, np.float32)
    centre[3, 3:7] = [1, 2, 3, 4]
    centre[4, 3:7] = [5, np.nan, np.nan, 8]
    centre[5, 3:7] = [9, 10, 11, 12]
    centre[6, 3:7] = np.nan  # a row of the FOV without any estimate
    filled, conf = row_fill(centre, rig)
    np.testing.assert_array_equal(filled[3], [1, 1, 1, 1, 2, 3, 4, 4, 4, 4])
    np.testing.assert_array_equal(filled[4, 3:7], [5, 5, 8, 8])  # holes: nearest in row (ties go left)
    np.testing.assert_array_equal(filled[0], filled[3])  # rows above copy the top row with values
    np.testing.assert_array_equal(filled[6], filled[5])  # rows without values copy the nearest row
    np.testing.assert_array_equal(filled[8], filled[5])
    assert conf[3, 4] == 1.0 and 0 < conf[0, 0] < conf[3, 0] < 1.0
