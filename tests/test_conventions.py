"""The one point-to-cell rule of windplan.conventions."""

import numpy as np

from windplan.conventions import cell_index


def test_cell_index_follows_the_half_open_cells_and_clips_into_the_grid():
    origin, dx, shape = (10.0, -2.0, 0.0), 0.5, (4, 3, 2)
    points = np.array([[10.0, -2.0, 0.0],      # the lower corner: cell 0
                       [10.49, -1.51, 0.49],   # still cell 0
                       [10.5, -1.5, 0.5],      # a face belongs to the cell above it
                       [12.0, -0.5, 1.0],      # the upper faces belong to the last cell
                       [9.0, 5.0, -3.0]])      # outside: clipped
    expected = [[0, 0, 0], [0, 0, 0], [1, 1, 1], [3, 2, 1], [0, 2, 0]]
    np.testing.assert_array_equal(cell_index(points, origin, dx, shape), expected)
    assert cell_index((10.7, -1.2, 0.9), origin, dx, shape).tolist() == [1, 1, 1]
    assert cell_index(points.reshape(5, 1, 3), origin, dx, shape).shape == (5, 1, 3)
