"""The map at infinity as a 3x3 matrix: a similarity's parameters read back as they were given."""

import numpy as np
import pytest

from app.geometry.homography import apply_map, map_centre_scale_rotation, similarity_tele_to_wide


def test_similarity_parameters_round_trip():
    H = similarity_tele_to_wide((400.25, 180.5), 0.51, -0.7, (250, 600))
    (cx, cy), s, rot = map_centre_scale_rotation(H, (250, 600))
    assert (cx, cy) == pytest.approx((400.25, 180.5)) and s == pytest.approx(0.51) and rot == pytest.approx(-0.7)
    # positive roll turns the tele's rows clockwise on screen: its right end lands lower in the wide image
    _, y = apply_map(similarity_tele_to_wide((0, 0), 1.0, 1.0, (10, 10)), np.array([0.0, 9.0]), np.array([4.5, 4.5]))
    assert y[1] > y[0]
