"""Errors of the flight stage."""

from windplan.errors import WindplanError


class FlightError(WindplanError, RuntimeError):
    """A flight that must not start or could not run: a bad plan, a geofence breach, no radio, no tracking."""
