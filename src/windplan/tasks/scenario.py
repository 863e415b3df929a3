"""The ``scenario`` config group under Hydra: what to write after ``scenario=`` to get a scenario back.

The scenario config itself is plain data: :func:`windplan.geometry.scenario.build_scene` turns it
into a scene, :func:`windplan.cfd.flows.read_flow` reads the flow shard computed for it.
"""

from __future__ import annotations

from typing import Any


def scenario_option(cfg: Any) -> str:
    """What to write after ``scenario=`` to get the scenario of ``cfg`` back: Hydra's choice of the config
    group when running under Hydra (``helsinki``), else the scenario's name."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return str(HydraConfig.get().runtime.choices["scenario"])
    except (ValueError, KeyError):  # not under @hydra.main (e.g. a composed config), or no scenario group
        return str(cfg.scenario.name)
