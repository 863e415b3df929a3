"""How every root script reports what the user must fix: one line, ``error: <message>``, exit code 1.

A root script is a Hydra task function, refused requests made into one line by
:func:`refusals`, run by :func:`main`::

    @hydra.main(version_base="1.3", config_path="conf", config_name="plan")
    @refusals
    def task(cfg: DictConfig) -> None:
        from windplan.tasks.plan import run

        run(cfg)

    if __name__ == "__main__":
        main(task)

What counts as the user's to fix: a :class:`~windplan.errors.WindplanError` (every stage's
errors and the tasks' own :class:`TaskError`), also when Hydra's ``instantiate`` wraps one; a
config that cannot be composed (an unknown group option such as ``backend=warp``, a key
that does not exist, bad override syntax); a ``???`` value left unset or an interpolation
that cannot be resolved. Anything else is a bug and keeps its traceback.

A refused run leaves nothing behind: the run directory Hydra made for it is removed when it
holds nothing but Hydra's own files (``.hydra/`` and the job's log).
"""

from __future__ import annotations

import functools
import logging
import os
import re
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from windplan.checks import check_number
from windplan.errors import WindplanError

T = TypeVar("T")


class TaskError(WindplanError, ValueError):
    """A request a task cannot serve: a bad or missing config value (the message names it and how to fix it)."""


def config_number(value: Any, key: str, *, minimum: float | None = None, unit: str = "", integer: bool = False,
                  error: type[TaskError] | None = None) -> Any:
    """A config value that must be a finite number (>= ``minimum``; whole with ``integer``), as a float
    (an int); else ``error`` (a :class:`TaskError`) naming ``key`` and the value
    (:func:`windplan.checks.check_number`)."""
    return check_number(value, key, minimum=minimum, unit=unit, integer=integer, error=error or TaskError,
                        shown=f"{key}={value}")


def user_error(exc: BaseException) -> BaseException | None:
    """The error the user must fix behind ``exc`` (itself, or what Hydra's ``instantiate`` wrapped), else None."""
    from omegaconf.errors import InterpolationResolutionError, MissingMandatoryValue

    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, (WindplanError, MissingMandatoryValue, InterpolationResolutionError)):
            return e
        e = e.__cause__
    return None


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (Hydra's and OmegaConf's span several)."""
    from hydra.errors import MissingConfigException
    from omegaconf.errors import MissingMandatoryValue

    text = str(exc)
    if isinstance(exc, MissingMandatoryValue) and getattr(exc, "full_key", None):
        return f"{exc.full_key} is not set (??? in the config): give {exc.full_key}=<value>"
    if isinstance(exc, MissingConfigException) and exc.options:
        text = f"{text.splitlines()[0]}; the options are {', '.join(sorted(exc.options))}"
    lines = [line.strip() for line in text.splitlines() if line.strip() and not line.startswith("\t")]
    lines = [line for line in lines if not line.startswith(("Available options in", "Config search path",
                                                             "provider=", "full_key:", "object_type="))]
    return "; ".join(lines) or type(exc).__name__


def _forget_refused_run() -> None:
    """Remove the run directory of the current Hydra job if it holds nothing but Hydra's files."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hydra_cfg = HydraConfig.get()
    except (ImportError, ValueError):  # not under @hydra.main (a test calling the task function)
        return
    run_dir = Path(hydra_cfg.runtime.output_dir)
    own = {hydra_cfg.output_subdir or ".hydra", f"{hydra_cfg.job.name}.log"}
    if not run_dir.is_dir() or any(p.name not in own for p in run_dir.iterdir()):
        return
    for logger in (logging.getLogger(), *logging.Logger.manager.loggerDict.values()):
        for handler in list(getattr(logger, "handlers", [])):
            if isinstance(handler, logging.FileHandler) and Path(handler.baseFilename).parent == run_dir:
                handler.close()
                logger.removeHandler(handler)
    shutil.rmtree(run_dir, ignore_errors=True)


def refusals(task: Callable[[Any], T]) -> Callable[[Any], T]:
    """Turn the user errors of a Hydra task function into ``error: <message>`` and exit code 1 (see the module)."""

    @functools.wraps(task)
    def guarded(cfg: Any) -> T:
        try:
            return task(cfg)
        except Exception as exc:
            cause = user_error(exc)
            if cause is None:
                raise
            _forget_refused_run()
            raise SystemExit(f"error: {one_line(cause)}") from None

    return guarded


def main(hydra_task: Callable[[], Any]) -> None:
    """Run a ``@hydra.main`` function; a config that cannot be composed is one ``error:`` line, not a traceback."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    previous = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"  # let composition errors reach us instead of Hydra's multi-line report
    try:
        hydra_task()
    except (HydraException, OmegaConfBaseException) as exc:
        raise SystemExit(f"error: {one_line(exc)}") from None
    except ValueError as exc:
        # Hydra's override parser reads `group=null` as None and fails with a bare ValueError.
        if "Config group override must be a string" not in str(exc):
            raise
        nulls = [a for a in sys.argv[1:] if re.fullmatch(r"[\w/]+=null", a)]
        raise SystemExit(f"error: {', '.join(nulls) or 'group=null'}: a config group needs one of its options, "
                         f"not null") from None
    finally:
        if previous is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = previous
