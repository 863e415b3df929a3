"""Errors and warnings of the geometry stage."""


class GeometryError(ValueError):
    """Bad geometry input: a missing or corrupt file, an impossible grid, a tile off the map."""


class GeometryWarning(UserWarning):
    """Geometry that was accepted but changed or suspicious (clipped, empty, repaired)."""
