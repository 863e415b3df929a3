"""Wind-aware flight plans:  python plan.py  |  python plan.py compare=true  |  python plan.py source=cfd"""

import os
from pathlib import Path

import hydra
from omegaconf import DictConfig

from windplan.tasks.cli import main, refusals

os.environ.setdefault("WINDPLAN_ROOT", str(Path(__file__).resolve().parent))


@hydra.main(version_base="1.3", config_path="conf", config_name="plan")
@refusals
def task(cfg: DictConfig) -> None:
    from windplan.tasks.plan import run

    run(cfg)


if __name__ == "__main__":
    main(task)
