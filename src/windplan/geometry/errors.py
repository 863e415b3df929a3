"""Errors and warnings of the geometry stage, and :func:`check_positive` for its inputs."""

from __future__ import annotations

from windplan.checks import check_number
from windplan.errors import WindplanError


class GeometryError(WindplanError, ValueError):
    """Bad geometry input: a missing or corrupt file, an impossible grid, a tile off the map."""


class GeometryWarning(UserWarning):
    """Geometry that was accepted but changed or suspicious (clipped, empty, repaired)."""


def check_positive(name: str, value: float) -> float:
    """Return ``value`` as a float if it is a finite number > 0, else raise :class:`GeometryError`."""
    return check_number(value, name, minimum=0, strict=True, error=GeometryError)
