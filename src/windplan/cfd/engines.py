"""The CFD engines by name: :func:`make_solver`.

Each engine module (``lbmpy_engine``, ``xlb_engine``) builds on :mod:`windplan.cfd.solver`
and is imported here only when asked for, so the interface never imports an engine.
"""

from __future__ import annotations

import importlib.util
from typing import Any

from windplan.cfd.errors import CFD_INSTALL_HINT, XLB_INSTALL_HINT, CfdError, EngineUnavailableError
from windplan.cfd.solver import Solver

ENGINES: tuple[str, ...] = ("lbmpy", "xlb")


def _require(modules: tuple[str, ...], engine: str, hint: str) -> None:
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise EngineUnavailableError(
            f"the {engine} engine needs {', '.join(missing)}, which is not installed: run `{hint}`")


def make_solver(engine: str = "lbmpy", **options: Any) -> Solver:
    """The CFD engine named ``engine``, configured with engine-specific ``options``.

    Parameters
    ----------
    engine
        ``"lbmpy"`` (CPU, :class:`windplan.cfd.lbmpy_engine.LbmpySolver`) or ``"xlb"`` (the paper's
        GPU solver, :class:`windplan.cfd.xlb_engine.XlbSolver`).
    options
        Keyword options of the engine's constructor (the shared ones: :class:`windplan.cfd.options.EngineOptions`).

    Raises
    ------
    CfdError
        Unknown engine, or an unknown or bad option.
    EngineUnavailableError
        The engine's optional dependencies are missing; the message gives the install command.
    """
    name = str(engine).strip().lower()
    if name == "lbmpy":
        _require(("lbmpy", "pystencils"), "lbmpy", CFD_INSTALL_HINT)
        from windplan.cfd.lbmpy_engine import LbmpySolver as engine_class
    elif name == "xlb":
        _require(("xlb", "warp", "jax"), "xlb", XLB_INSTALL_HINT)
        from windplan.cfd.xlb_engine import XlbSolver as engine_class
    else:
        raise CfdError(f"unknown CFD engine {engine!r}; choose one of {ENGINES}")
    try:
        return engine_class(**options)
    except TypeError as exc:  # an option the engine does not have
        raise CfdError(f"bad option for the {name} engine: {exc}") from None
