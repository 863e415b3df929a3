"""Fly plans and score them:  python fly.py plan=<plan.json | plan.py run dir> backend=sim trials=3"""

import os
from pathlib import Path

import hydra
from omegaconf import DictConfig

from windplan.tasks.cli import main, refusals

os.environ.setdefault("WINDPLAN_ROOT", str(Path(__file__).resolve().parent))


@hydra.main(version_base="1.3", config_path="conf", config_name="fly")
@refusals
def task(cfg: DictConfig) -> None:
    from windplan.tasks.fly import run

    run(cfg)


if __name__ == "__main__":
    main(task)
