"""Build a scene and write its pictures:  python scene.py scenario=scenario2"""

import os
from pathlib import Path

import hydra
from omegaconf import DictConfig

from windplan.tasks.cli import main, refusals

os.environ.setdefault("WINDPLAN_ROOT", str(Path(__file__).resolve().parent))


@hydra.main(version_base="1.3", config_path="conf", config_name="scene")
@refusals
def task(cfg: DictConfig) -> None:
    from windplan.tasks.scene import run

    run(cfg)


if __name__ == "__main__":
    main(task)
