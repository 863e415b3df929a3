"""Errors of the planning stage."""

from windplan.errors import WindplanError


class PlanningError(WindplanError, ValueError):
    """A plan that cannot be made: bad endpoints, a blocked corridor, a corrupt cost or plan file."""
