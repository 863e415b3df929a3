"""The error of the study stage."""

from windplan.errors import WindplanError


class StudyError(WindplanError, ValueError):
    """A study or calibration request that cannot be served (one line: what and how to fix it)."""
