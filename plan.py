"""Wind-aware flight plans:  python plan.py  |  python plan.py compare=true  |  python plan.py source=cfd"""

import os
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

os.environ.setdefault("WINDPLAN_ROOT", str(Path(__file__).resolve().parent))


@hydra.main(version_base="1.3", config_path="conf", config_name="plan")
def main(cfg: DictConfig) -> None:
    from windplan.tasks.plan import PlanTaskError, run

    try:
        run(cfg)
    except PlanTaskError as exc:
        sys.exit(f"plan.py: {exc}")


if __name__ == "__main__":
    main()
