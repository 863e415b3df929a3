import math

import numpy as np
import pytest

from windplan.geometry import Box, GeometryError, GeometryWarning, Scene, grid_shape
from windplan.geometry.scene import extrude


def test_scene_geometry_follows_the_cell_centre_convention(two_box_occupancy):
    scene = Scene(two_box_occupancy, dx=2.0, origin=(100.0, 200.0, 0.0), name="boxes")
    assert scene.shape == (24, 16, 10)
    assert scene.extent == (48.0, 32.0, 20.0)
    assert scene.axis_centres(0)[0] == 101.0 and scene.axis_centres(2)[-1] == 19.0
    assert scene.index_of((101.0, 201.0, 0.5)) == (0, 0, 0)
    assert scene.index_of((148.0, 232.0, 20.0)) == (23, 15, 9)  # the upper faces belong to the last cell
    np.testing.assert_allclose(scene.cell_centre((5, 4, 0)), (111.0, 209.0, 1.0))
    heights = scene.heightmap()
    assert heights[6, 5] == 8.0 and heights[15, 10] == 14.0 and heights[0, 0] == 0.0
    assert scene.plan_area_fraction() == pytest.approx(32 / (24 * 16))


def test_scene_occupancy_is_copied_and_read_only(two_box_occupancy):
    scene = Scene(two_box_occupancy, dx=1.0)
    two_box_occupancy[:] = False
    assert scene.occupancy.sum() == 4 * 4 * 4 + 4 * 4 * 7
    with pytest.raises(ValueError):
        scene.occupancy[0, 0, 0] = True


@pytest.mark.parametrize("dx", [0.0, -1.0, math.nan, math.inf, "four", None])
def test_bad_spacing_is_refused(two_box_occupancy, dx):
    with pytest.raises(GeometryError, match="dx"):
        Scene(two_box_occupancy, dx=dx)


@pytest.mark.parametrize("extent", [(0.0, 1.0, 1.0), (-2.0, 1.0, 1.0), (math.nan, 1.0, 1.0)])
def test_bad_domain_size_is_refused(extent):
    with pytest.raises(GeometryError, match="domain size"):
        grid_shape(extent, 0.1)


@pytest.mark.parametrize(
    "occupancy", [np.zeros((4, 4), bool), np.zeros((4, 0, 4), bool), np.zeros((4, 4, 4), np.uint8)]
)
def test_bad_occupancy_is_refused(occupancy):
    with pytest.raises(GeometryError, match="occupancy"):
        Scene(occupancy, dx=1.0)


def test_points_outside_the_domain_are_refused(two_box_occupancy):
    scene = Scene(two_box_occupancy, dx=1.0)
    with pytest.raises(GeometryError, match="outside the domain"):
        scene.index_of((30.0, 1.0, 1.0))
    with pytest.raises(GeometryError, match="finite"):
        scene.index_of((math.nan, 1.0, 1.0))


def test_box_validates_and_contains():
    box = Box.from_centre((1.0, 2.0), (2.0, 1.0), (0.0, 3.0))
    assert box.lo == (0.0, 1.5, 0.0) and box.hi == (2.0, 2.5, 3.0)
    assert box.contains(np.array([[1.0, 2.0, 1.0], [3.0, 2.0, 1.0]])).tolist() == [True, False]
    with pytest.raises(GeometryError, match="exceed"):
        Box((0, 0, 0), (1, 0, 1))


def test_extrude_clips_a_building_taller_than_the_domain():
    occ = np.zeros((4, 4, 5), dtype=bool)
    zs = (np.arange(5) + 0.5) * 2.0
    footprint = np.ones((2, 2), dtype=bool)
    with pytest.warns(GeometryWarning, match="clipped"):
        clipped = extrude(occ, (slice(1, 3), slice(0, 2)), footprint, zs, 2.0, 0.0, 25.0, name="tower")
    assert clipped and occ[1:3, 0:2, :].all() and occ.sum() == 20
    assert not extrude(occ, (slice(0, 1), slice(0, 1)), np.ones((1, 1), bool), zs, 2.0, 4.0, 6.0)
    assert occ[0, 0].tolist() == [False, False, True, False, False]
