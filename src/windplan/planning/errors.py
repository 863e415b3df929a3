"""Errors of the planning stage."""


class PlanningError(ValueError):
    """A plan that cannot be made: bad endpoints, a blocked corridor, a corrupt cost or plan file."""
