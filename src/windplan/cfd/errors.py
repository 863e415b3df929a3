"""Errors of the CFD stage."""

from __future__ import annotations

from windplan.errors import WindplanError


class CfdError(WindplanError, ValueError):
    """Bad CFD input: a negative or NaN wind speed, a blocked inlet, a grid too small for the outlet buffer,
    an unknown engine or option."""


class EngineUnavailableError(WindplanError, ImportError):
    """A CFD engine whose optional dependencies are not installed; the message says how to install them."""


class EngineFailure(RuntimeError):
    """The engine itself failed during a run (a bug, out of memory, a kernel or XLA error): not a physical
    instability, so a campaign never records the sample as rejected and a resume runs it again."""


CFD_INSTALL_HINT = 'pip install -e ".[cfd]"'
XLB_INSTALL_HINT = 'pip install -e ".[xlb]"  (xlb==0.3.1 warp-lang==1.10.1 jax==0.10.1 jaxlib==0.10.1)'
