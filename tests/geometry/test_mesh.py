import pytest
import trimesh

from windplan.geometry import Box, GeometryError, GeometryWarning
from windplan.geometry.mesh import scene_from_mesh


@pytest.fixture()
def courtyard_mesh(tmp_path):
    """A ring building 1 m across and 0.6 m tall around a 0.4 m round courtyard, as an STL."""
    mesh = trimesh.creation.annulus(r_min=0.2, r_max=0.5, height=0.6, sections=64)
    mesh.apply_translation((0.5, 0.5, 0.3))
    path = tmp_path / "courtyard.stl"
    mesh.export(path)
    return path


@pytest.mark.parametrize("suffix", ["stl", "obj", "ply"])
def test_mesh_volume_is_kept_and_courtyard_stays_open(courtyard_mesh, tmp_path, suffix):
    path = tmp_path / f"model.{suffix}"
    trimesh.load(courtyard_mesh).export(path)
    scene = scene_from_mesh(path, dx=0.05, padding=0.2)
    assert scene.shape == (28, 28, 16) and scene.origin == pytest.approx((-0.2, -0.2, 0.0))
    volume = scene.occupancy.sum() * scene.dx**3
    assert volume == pytest.approx(scene.source["mesh_volume_m3"], rel=0.03)  # no inflation
    centre = scene.index_of((0.5, 0.5, 0.3))
    assert not scene.occupancy[centre] and scene.occupancy[scene.index_of((0.15, 0.5, 0.3))]
    assert scene.source["kind"] == "mesh"


def test_mesh_in_millimetres_with_an_explicit_domain(courtyard_mesh, tmp_path):
    mesh = trimesh.load(courtyard_mesh)
    mesh.apply_scale(1000.0)
    path = tmp_path / "mm.stl"
    mesh.export(path)
    scene = scene_from_mesh(path, dx=0.1, scale=0.001, domain=Box((-1, -1, 0), (2, 2, 1)))
    assert scene.shape == (30, 30, 10)
    assert scene.occupancy.sum() * 0.1**3 == pytest.approx(scene.source["mesh_volume_m3"], rel=0.15)


def test_mesh_with_a_small_hole_is_repaired_with_a_warning(tmp_path):
    box = trimesh.creation.box(extents=(1, 1, 1))
    box.apply_translation((0.5, 0.5, 0.5))
    box.faces = box.faces[:-1]
    path = tmp_path / "holed.obj"
    box.export(path)
    with pytest.warns(GeometryWarning, match="repaired"):
        scene = scene_from_mesh(path, dx=0.1)
    assert scene.occupancy.all()
    with pytest.raises(GeometryError, match="not watertight"):
        scene_from_mesh(path, dx=0.1, repair=False)


def test_open_surface_is_refused(tmp_path):
    sheet = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]],
                            faces=[[0, 1, 4], [1, 2, 4], [2, 3, 4]])
    path = tmp_path / "open.stl"
    sheet.export(path)
    with pytest.raises(GeometryError, match="not watertight"):
        scene_from_mesh(path, dx=0.1)


def test_missing_and_corrupt_meshes(tmp_path):
    with pytest.raises(GeometryError, match="not found"):
        scene_from_mesh(tmp_path / "nope.stl", dx=0.1)
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat nonsense\n\x00\x01garbage")
    with pytest.raises(GeometryError, match="could not read|no triangles"):
        scene_from_mesh(bad, dx=0.1)
    assert bad.read_bytes().startswith(b"ply")  # the input is left as it was
    with pytest.raises(GeometryError, match="dx"):
        scene_from_mesh(bad, dx=0.0)
