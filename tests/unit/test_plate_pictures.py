"""Column states of the face-on plate maps, and the hole's frame they draw."""

import numpy as np
import pytest

from hybrid_fx.analysis import region_axes, region_frame
from hybrid_fx.plate_pictures import column_states, plate_map

# Three columns of two elements each (front element at depth +1, rear at -1).
LABELS = np.array([0, 0, 1, 1, 2, 2])
DEPTH = np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])


@pytest.mark.parametrize("intact, front, back", [
    ([1, 1, 1, 1, 1, 1], [0, 0, 0], [0, 0, 0]),
    ([1, 0, 1, 1, 1, 1], [1, 0, 0], [1, 0, 0]),  # rear element of column 0 failed
    ([0, 1, 1, 1, 1, 1], [1, 0, 0], [0, 0, 0]),  # front element only: the rear face is whole
    ([1, 1, 0, 1, 0, 0], [0, 1, 2], [0, 1, 2]),  # column 1's rear (listed first); 2 is through
])
def test_front_counts_any_failed_element_back_only_the_rear_one(intact, front, back):
    intact = np.array(intact, dtype=bool)
    assert column_states(LABELS, intact, DEPTH, side="front").tolist() == front
    assert column_states(LABELS, intact, DEPTH, side="back").tolist() == back
    with pytest.raises(ValueError, match="side"):
        column_states(LABELS, intact, DEPTH, side="top")


def test_region_frame_finds_the_middle_and_axes_of_a_rotated_strip():
    # Given a strip of 9 x 3 unit columns rotated by 30 deg about (2, -1),
    # Then the frame's middle is (2, -1), its major axis along 30 deg, sizes 9 and 3.
    a = np.radians(30.0)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    grid = np.array([(i, j) for i in range(-4, 5) for j in (-1, 0, 1)], dtype=float)
    uv = grid @ rot.T + np.array([2.0, -1.0])
    mid, axes, size = region_frame(uv, np.ones(len(uv)))
    np.testing.assert_allclose(mid, [2.0, -1.0], atol=1e-12)
    assert abs(axes[:, 0] @ rot[:, 0]) == pytest.approx(1.0)
    np.testing.assert_allclose(size, [9.0, 3.0])
    assert region_axes(uv, np.ones(len(uv))) == pytest.approx((9.0, 3.0))


def test_a_plate_map_without_a_hole_is_drawn(tmp_path):
    centre = np.array([[0.0, 0.0], [0.1, 0.0]])
    plate_map(tmp_path / "p.png", title="t", centre=centre, extent=np.full((2, 2), 0.1),
              state=np.array([0, 1]), hole=np.zeros(2, bool), hole_frame=None, mirror=True)
    assert (tmp_path / "p.png").stat().st_size > 0
