"""Errors of the CFD stage."""

from __future__ import annotations


class CfdError(ValueError):
    """Bad CFD input: a negative or NaN wind speed, a blocked inlet, a grid too small for the outlet buffer,
    an unknown engine or option."""


class EngineUnavailableError(ImportError):
    """A CFD engine whose optional dependencies are not installed; the message says how to install them."""
