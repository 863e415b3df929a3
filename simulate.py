"""Lattice-Boltzmann wind:  python simulate.py scenario=scenario1  |  python simulate.py campaign=dataset"""

import os
from pathlib import Path

import hydra
from omegaconf import DictConfig

from windplan.tasks.cli import main, refusals

os.environ.setdefault("WINDPLAN_ROOT", str(Path(__file__).resolve().parent))


@hydra.main(version_base="1.3", config_path="conf", config_name="simulate")
@refusals
def task(cfg: DictConfig) -> None:
    from windplan.tasks.simulate import run

    run(cfg)


if __name__ == "__main__":
    main(task)
