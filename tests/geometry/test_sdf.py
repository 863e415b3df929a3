import numpy as np
import pytest

from windplan.geometry import Scene
from windplan.geometry.sdf import signed_distance


def test_signed_distance_sign_and_half_cell_offset(two_box_occupancy):
    sdf = signed_distance(two_box_occupancy, dx=2.0)
    assert sdf.dtype == np.float32 and sdf.shape == two_box_occupancy.shape
    assert (sdf[two_box_occupancy] < 0).all() and (sdf[~two_box_occupancy] > 0).all()
    assert sdf[9, 5, 1] == pytest.approx(1.0)  # fluid next to a wall: half a cell
    assert sdf[8, 5, 1] == pytest.approx(-1.0)  # solid next to fluid
    assert sdf[12, 5, 1] == pytest.approx(4 * 2.0 - 1.0)  # four cells from the nearest solid


def test_ground_plane_is_not_an_obstacle():
    occ = np.zeros((9, 9, 12), dtype=bool)
    occ[4, 4, :3] = True  # a thin mast
    sdf = signed_distance(occ, dx=1.0)
    # Above the open floor far from the mast, distance is to the mast, not to the floor.
    assert sdf[0, 0, 0] == pytest.approx(np.hypot(4, 4) - 0.5)
    # Straight above the mast top the distance grows with height.
    assert sdf[4, 4, 3] == pytest.approx(0.5) and sdf[4, 4, 8] == pytest.approx(5.5)


def test_edt_and_scipy_agree(two_box_occupancy):
    a = signed_distance(two_box_occupancy, 1.5, method="edt")
    b = signed_distance(two_box_occupancy, 1.5, method="scipy")
    np.testing.assert_allclose(a, b, atol=1e-5)
    with pytest.raises(ValueError, match="unknown distance method"):
        signed_distance(two_box_occupancy, 1.5, method="fmm")


def test_empty_scene_gets_a_finite_far_distance():
    scene = Scene(np.zeros((4, 5, 6), dtype=bool), dx=2.0)
    sdf = scene.sdf()
    assert np.isfinite(sdf).all() and np.allclose(sdf, 2.0 * np.sqrt(16 + 25 + 36))
