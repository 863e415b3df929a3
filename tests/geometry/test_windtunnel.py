import numpy as np
import pytest

from windplan.geometry import Box, GeometryError
from windplan.geometry.windtunnel import Cylinder, named_scene, primitive_scene, scenario1, scenario2, variant


@pytest.mark.parametrize("dx", [0.1, 0.05, 0.025])
def test_scenario1_has_a_tiered_tower_and_a_lower_block(dx):
    scene = scenario1(dx)
    assert scene.shape == tuple(round(e / dx) for e in (5.0, 3.0, 3.0)) and scene.extent == pytest.approx((5.0, 3.0, 3.0))
    heights = scene.heightmap()
    tower = scene.index_of((1.4, 1.8, 0.1))[:2]
    block = scene.index_of((2.4, 1.1, 0.1))[:2]
    assert heights[tower] == pytest.approx(2.2) and heights[block] == pytest.approx(1.5)
    # Both are 0.5 m wide at the base; the tower narrows to 0.4 m and 0.3 m (setbacks).
    widths = [scene.occupancy[tower[0], :, scene.index_of((1.4, 1.8, z))[2]].sum() * dx for z in (0.5, 1.3, 2.0)]
    assert widths == pytest.approx([0.5, 0.4, 0.3])
    assert scene.occupancy[block[0], :, scene.index_of((2.4, 1.1, 1.4))[2]].sum() * dx == pytest.approx(0.5)
    assert scene.source["kind"] == "windtunnel" and len(scene.source["boxes"]) == 5


def test_scenario2_is_a_staggered_grid_of_identical_cylinders():
    scene = scenario2(0.05)
    cyls = scene.source["cylinders"]
    assert len(cyls) == 12 and {c["radius"] for c in cyls} == {0.15} and {c["height"] for c in cyls} == {1.5}
    ys_first = sorted(c["centre"][1] for c in cyls if c["centre"][0] == 1.0)
    ys_second = sorted(c["centre"][1] for c in cyls if c["centre"][0] == 1.6)
    assert np.allclose(np.array(ys_second) - np.array(ys_first), 0.3)  # offset rows
    # Cell-centre rasterising approaches the true cross-section as the grid is refined.
    for dx, tolerance in [(0.05, 0.15), (0.01, 0.02)]:
        fine = scenario2(dx) if dx != scene.dx else scene
        area = fine.occupancy[:, :, 2].sum() * dx**2 / 12
        assert area == pytest.approx(np.pi * 0.15**2, rel=tolerance)


def test_named_scene_spacing_and_errors():
    assert named_scene("scenario2", dx=0.1).shape == (50, 30, 30)
    with pytest.raises(GeometryError, match="unknown built-in scene"):
        named_scene("scenario3")
    with pytest.raises(GeometryError, match="dx"):
        named_scene("scenario1", dx=-0.05)
    with pytest.raises(GeometryError, match="does not fit"):
        primitive_scene("bad", 0.1, boxes=[Box((4.5, 0.0, 0.0), (5.5, 1.0, 1.0))])
    with pytest.raises(GeometryError, match="radius"):
        primitive_scene("bad", 0.1, cylinders=[Cylinder((1.0, 1.0), 0.0, 1.0)])


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_variants_are_seeded_different_and_fit_the_tunnel(name):
    a, b, again = variant(name, 1, dx=0.1), variant(name, 2, dx=0.1), variant(name, 1, dx=0.1)
    np.testing.assert_array_equal(a.occupancy, again.occupancy)
    assert (a.occupancy != b.occupancy).any()
    assert a.source["variant_of"] == name and a.source["seed"] == 1
    for seed in range(50):  # every variant keeps the approach flow and a free wake
        occ = variant(name, seed, dx=0.1).occupancy
        columns = np.flatnonzero(occ.any(axis=(1, 2)))
        assert columns.min() * 0.1 >= 0.5 and columns.max() * 0.1 <= 3.5
    with pytest.raises(GeometryError, match="unknown built-in scene"):
        variant("scenario9", 0)
