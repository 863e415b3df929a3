"""Train or evaluate the wind surrogate:  python train.py experiment=smoke  |  python train.py mode=eval ckpt_path=..."""

import os
from pathlib import Path

import hydra
from omegaconf import DictConfig

from windplan.tasks.cli import main, refusals

os.environ.setdefault("WINDPLAN_ROOT", str(Path(__file__).resolve().parent))


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
@refusals
def task(cfg: DictConfig) -> float | None:
    from windplan.tasks.train import run

    result = run(cfg)
    # A sweeper (Optuna) minimises the returned value; the plain launcher ignores it.
    value = result.get(cfg.get("optimized_metric") or "", None) if cfg.mode == "train" else None
    return None if value is None else float(value)


if __name__ == "__main__":
    main(task)
