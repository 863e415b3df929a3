"""Errors of the data stage."""

from windplan.errors import WindplanError


class DataError(WindplanError, ValueError):
    """A dataset that cannot serve training: no usable samples, an empty split, a bad option."""
