"""Errors of the data stage."""


class DataError(ValueError):
    """A dataset that cannot serve training: no usable samples, an empty split, a bad option."""
