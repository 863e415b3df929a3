"""Meshes (STL, OBJ, PLY...) to a scene, for wind-tunnel models and CAD cities.

A cell is solid when its centre lies inside the mesh (trimesh's ray-parity inside test),
so volumes are not inflated the way surface voxelisation inflates them. The test is only
meaningful for a closed surface: meshes that are not watertight get one repair attempt
(merge duplicate vertices, fill holes, fix normals) and are refused if still open.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from windplan.conventions import cell_centres
from windplan.geometry.errors import GeometryError, GeometryWarning, check_positive
from windplan.geometry.scene import Box, Scene, grid_shape


def load_mesh(path: str | Path, scale: float = 1.0, repair: bool = True):
    """Load a watertight triangle mesh [m after ``scale``] with trimesh.

    Raises :class:`GeometryError` for a missing, unreadable or empty file, or a surface
    that is still open after the repair attempt (``repair=False`` skips the attempt).
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise GeometryError(f"mesh file not found: {path}")
    scale = check_positive("mesh scale", scale)
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise GeometryError(f"could not read mesh {path}: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise GeometryError(f"mesh {path} holds no triangles")
    if scale != 1.0:
        mesh.apply_scale(scale)
    if not mesh.is_watertight:
        if repair:
            mesh.merge_vertices()
            trimesh.repair.fill_holes(mesh)
            trimesh.repair.fix_normals(mesh)
        if not mesh.is_watertight:
            open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
            raise GeometryError(
                f"mesh {path} is not watertight ({open_edges} open edges"
                f"{' after merging vertices and filling holes' if repair else ''}); "
                "inside/outside is undefined for an open surface: close it in a mesh tool"
            )
        warnings.warn(f"mesh {path} was not watertight; repaired by merging vertices and filling holes",
                      GeometryWarning, stacklevel=2)
    return mesh


def scene_from_mesh(
    path: str | Path,
    dx: float,
    domain: Box | None = None,
    scale: float = 1.0,
    padding: float = 0.0,
    repair: bool = True,
    name: str | None = None,
) -> Scene:
    """Voxelise a closed mesh at cell centres.

    Parameters
    ----------
    path
        STL / OBJ / PLY / any format trimesh reads. Coordinates are metres after ``scale``,
        z up; the ground is the domain's lower z face.
    dx
        Grid spacing [m].
    domain
        The domain in mesh coordinates [m]. Default: the mesh's bounding box, grown by
        ``padding`` [m] on the four sides and the top (not below: the mesh stands on the floor).
    scale
        Factor applied to the mesh coordinates first (e.g. 0.001 for millimetres).
    repair
        Try to close a mesh that is not watertight (with a warning) instead of refusing it.
    """
    dx = check_positive("dx", dx)
    mesh = load_mesh(path, scale=scale, repair=repair)
    if domain is None:
        lo, hi = mesh.bounds
        pad = 0.0 if padding == 0.0 else check_positive("padding", padding)
        domain = Box((lo[0] - pad, lo[1] - pad, lo[2]), (hi[0] + pad, hi[1] + pad, hi[2] + pad))
    shape = grid_shape(tuple(h - l for l, h in zip(domain.lo, domain.hi)), dx)
    centres = [cell_centres(shape[a], dx, domain.lo[a]) for a in range(3)]
    occ = np.zeros(shape, dtype=bool)
    # Only cells inside the mesh's bounding box can be solid: test those alone.
    lo, hi = mesh.bounds
    sel = [np.flatnonzero((c >= lo[a]) & (c <= hi[a])) for a, c in enumerate(centres)]
    if all(len(s) for s in sel):
        X, Y, Z = np.meshgrid(*(centres[a][sel[a]] for a in range(3)), indexing="ij")
        inside = mesh.contains(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]))
        occ[np.ix_(*sel)] = inside.reshape(X.shape)
    source = {"kind": "mesh", "file": str(path), "scale": scale, "faces": len(mesh.faces),
              "mesh_volume_m3": float(mesh.volume)}
    return Scene(occ, dx, domain.lo, name=name or Path(path).stem, source=source)
