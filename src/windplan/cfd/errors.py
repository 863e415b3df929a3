"""Errors of the CFD stage."""

from __future__ import annotations


class CfdError(ValueError):
    """Bad CFD input: a negative or NaN wind speed, a blocked inlet, a grid too small for the outlet buffer,
    an unknown engine or option."""


class EngineUnavailableError(ImportError):
    """A CFD engine whose optional dependencies are not installed; the message says how to install them."""


class EngineFailure(RuntimeError):
    """The engine itself failed during a run (a bug, out of memory, a kernel or XLA error): not a physical
    instability, so a campaign never records the sample as rejected and a resume runs it again."""
