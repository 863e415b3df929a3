"""Task layer: the only code that knows about Hydra. Each task exposes ``run(cfg)`` (or ``run(request)``).

Root scripts and ``bench/`` scripts reach the configs only through this layer: :func:`compose`
is the one call of Hydra's ``compose`` outside ``@hydra.main``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def conf_dir() -> Path:
    """The ``conf/`` folder: under ``WINDPLAN_ROOT`` when set (the root scripts set it), else this checkout's."""
    root = os.environ.get("WINDPLAN_ROOT")
    return (Path(root) if root else Path(__file__).resolve().parents[3]) / "conf"


def compose(config_name: str, overrides: Sequence[str] = ()) -> Any:
    """The config ``conf/<config_name>.yaml`` with ``overrides``, composed as its root script would compose it.

    A config that cannot be composed (an unknown option, a key that does not exist, bad override
    syntax) is one :class:`~windplan.tasks.cli.TaskError` line, as the root scripts say it.
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from windplan.tasks.cli import TaskError, one_line

    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            return hydra_compose(config_name=config_name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as exc:
        raise TaskError(one_line(exc)) from None
