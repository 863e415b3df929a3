import numpy as np
import pytest

from windplan.geometry import GeometryError, Scene
from windplan.geometry.rotation import (
    fields_to_model,
    fields_to_world,
    flow_angle_deg,
    model_cells_inside_world,
    rotate_points,
    to_model_frame,
)


@pytest.mark.parametrize(("wind_from", "phi"), [(270, 0), (180, 90), (90, 180), (0, 270), (225, 45), (-90, 0)])
def test_flow_angle_follows_the_meteorological_convention(wind_from, phi):
    assert flow_angle_deg(wind_from) == pytest.approx(phi)


def _square_scene() -> Scene:
    occ = np.zeros((20, 20, 6), dtype=bool)
    occ[2:5, 12:17, :4] = True  # north-west block
    occ[11:14, 3:6, :2] = True
    return Scene(occ, dx=3.0, origin=(1000.0, 2000.0, 0.0), name="square")


def test_wind_from_the_south_puts_northern_buildings_downstream():
    scene = _square_scene()
    model = to_model_frame(scene, 180.0)  # flow towards +y (north): model +x = world +y
    assert model.rotation_deg == 90.0 and model.source["wind_from_deg"] == 180.0
    assert model.occupancy.sum() == scene.occupancy.sum()
    # The northern block (world y index 12..16) sits at model x index 12..16.
    xs = np.flatnonzero(model.occupancy[:, :, 3].any(axis=1))
    assert xs.min() == 12 and xs.max() == 16


@pytest.mark.parametrize("wind_from", [180.0, 90.0, 0.0])
def test_quarter_turns_round_trip_exactly(wind_from):
    scene = _square_scene()
    model = to_model_frame(scene, wind_from)
    back = to_model_frame(model.with_occupancy(model.occupancy, rotation_deg=0.0), 540.0 - wind_from)
    np.testing.assert_array_equal(back.occupancy, scene.occupancy)


def test_oblique_round_trip_keeps_buildings_up_to_resampling():
    scene = _square_scene()
    model = to_model_frame(scene, 235.0)  # 35 degrees
    back = to_model_frame(model.with_occupancy(model.occupancy, rotation_deg=0.0), 305.0)
    mismatch = (back.occupancy != scene.occupancy).sum()
    assert mismatch <= 0.25 * scene.occupancy.sum()  # nearest-cell resampling moves only edge cells


def test_fields_round_trip_to_the_world_frame():
    scene = _square_scene()
    model = to_model_frame(scene, 225.0)  # wind from the south-west, flowing north-east
    nx, ny, nz = scene.shape
    # A uniform model-frame wind of 4 m/s along +x is 4 m/s towards the north-east in the world.
    fields = np.zeros((4, nx, ny, nz), dtype=np.float32)
    fields[0] = 4.0
    fields[3] = 0.7
    world = fields_to_world(fields, model)
    np.testing.assert_allclose(world[0], 4.0 / np.sqrt(2), atol=1e-5)
    np.testing.assert_allclose(world[1], 4.0 / np.sqrt(2), atol=1e-5)
    np.testing.assert_allclose(world[3], 0.7, atol=1e-6)
    # A field varying linearly in the world comes back after model-frame sampling.
    centres = np.stack(np.meshgrid(*(scene.axis_centres(a) for a in range(3)), indexing="ij"), axis=-1)
    model_points_in_world = rotate_points(centres, scene, model.rotation_deg)
    linear = lambda p: 0.01 * (p[..., 0] - 1000.0) + 0.02 * (p[..., 1] - 2000.0)
    sampled = np.zeros_like(fields)
    sampled[2] = linear(model_points_in_world)
    back = fields_to_world(sampled, model)
    interior = np.linalg.norm(centres[..., :2] - np.array([1030.0, 2030.0]), axis=-1) < 25.0
    np.testing.assert_allclose(back[2][interior], linear(centres)[interior], atol=1e-4)


def test_rotation_refuses_rotated_input_and_bad_fields():
    model = to_model_frame(_square_scene(), 180.0)
    with pytest.raises(GeometryError, match="already rotated"):
        to_model_frame(model, 90.0)
    with pytest.raises(GeometryError, match="fields must be"):
        fields_to_world(np.zeros((4, 3, 3, 3)), model)
    with pytest.raises(GeometryError, match="finite"):
        flow_angle_deg(float("nan"))


@pytest.mark.parametrize(("wind_from", "tolerance"), [(180.0, 1e-6), (235.0, 0.02)])
def test_fields_to_model_inverts_fields_to_world(wind_from, tolerance):
    scene = _square_scene()
    model = to_model_frame(scene, wind_from)
    i, j, k = np.meshgrid(*(np.arange(n, dtype=np.float32) for n in scene.shape), indexing="ij")
    smooth = np.stack([np.sin(i / 5) + np.cos(j / 7), np.cos(i / 6) * np.sin(j / 4), k / 6, 1 + np.sin(j / 5) ** 2])
    back = fields_to_model(fields_to_world(smooth, model), scene, wind_from)
    inside = model_cells_inside_world(scene, wind_from)
    assert inside.all() == (wind_from == 180.0)  # a quarter turn of a square grid loses no cell
    # Away from the rotated corners, where "nearest" filling takes over, the round trip returns the field.
    centre = np.hypot(i - 9.5, j - 9.5) < 7
    np.testing.assert_allclose(back[:, centre], smooth[:, centre], atol=tolerance)
