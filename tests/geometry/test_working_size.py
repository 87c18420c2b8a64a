"""The working grid a large pair runs on, and its rig there."""

import math

import pytest

from app.geometry import TeleWideRig
from app.geometry.working_size import (MIN_WORK_PIXELS, format_hw, is_reduced, rig_on_work_grid,
                                       work_hw_for_budget, work_scale_x)


def test_a_pair_within_the_budget_keeps_its_size():
    assert work_hw_for_budget((375, 1242), 500_000) == (375, 1242)
    assert not is_reduced((375, 1242), work_hw_for_budget((375, 1242), 500_000))


@pytest.mark.parametrize("hw", [(3000, 4000), (2688, 4032), (1056, 3648), (4000, 3000), (12000, 300)])
def test_a_larger_pair_gets_the_largest_grid_within_the_budget_with_its_aspect(hw):
    h, w = work_hw_for_budget(hw, 500_000)
    assert h * w <= 500_000 and (h + 1) * (w + 1) > 500_000
    assert w / h == pytest.approx(hw[1] / hw[0], rel=0.01)
    assert is_reduced(hw, (h, w)) and work_scale_x(hw, (h, w)) == w / hw[1]


def test_a_budget_below_the_minimum_is_refused():
    with pytest.raises(ValueError, match=str(MIN_WORK_PIXELS)):
        work_hw_for_budget((3000, 4000), MIN_WORK_PIXELS - 1)


def test_the_rig_on_the_working_grid_keeps_the_fov_and_caps_the_tele_at_the_wide_density():
    rig = TeleWideRig.centred((3000, 4000), 2.0)  # a phone: a 2x tele with the wide's pixel count
    work = rig_on_work_grid(rig, (612, 816))
    assert work.wide_hw == (612, 816)
    x0, y0, x1, y1 = work.tele_rect
    assert (x1 - x0, y1 - y0) == (408, 306) and (x0, y0) == (204, 153)
    # SGBM runs at tele resolution: on the working grid the tele has the wide's density, not twice it
    assert work.tele_hw == (306, 408) and work.tele_px_per_wide_px == 1.0
    paper = TeleWideRig.centred((3000, 4000), 2.0, tele_hw=(1500, 2000))
    assert rig_on_work_grid(paper, (612, 816)).tele_hw == (306, 408)
    assert rig_on_work_grid(rig, (3000, 4000)) is rig


def test_a_tele_fov_of_a_few_working_pixels_is_kept_at_the_rigs_minimum():
    rig = TeleWideRig.from_rect((3000, 4000), (0, 0, 20, 15), tele_hw=(15, 20))
    work = rig_on_work_grid(rig, (60, 80))
    assert work.tele_rect == (0, 0, 4, 4) and work.tele_hw == (4, 4)


def test_sizes_are_written_width_first():
    assert format_hw((612, 816)) == "816x612"
    assert math.isclose(work_scale_x((3000, 4000), (612, 816)), 0.204)
