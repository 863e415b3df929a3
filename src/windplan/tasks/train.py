"""``python train.py``: train the FiLM U-Net surrogate, or evaluate a checkpoint (``mode=eval``).

Every object comes from the config with ``_target_``; the only wiring done here is what
depends on another object: the data's grid multiple follows the network depth, the data
serves sampling errors when the model's loss uses them, and the model's normalisation
statistics and grid spacing come from the training split. ``threads`` sets torch's
intra-op threads before anything runs.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from windplan.tasks.cli import TaskError

log = logging.getLogger(__name__)


def _instantiate_all(group: DictConfig | None) -> list[Any]:
    """Instantiate every entry of a ``callbacks`` / ``logger`` group that has a ``_target_``."""
    if not group:
        return []
    return [hydra.utils.instantiate(v) for v in group.values() if isinstance(v, DictConfig) and "_target_" in v]


def _floats(metrics: dict[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in metrics.items()}


def write_synthetic(cfg: DictConfig) -> None:
    """Write the synthetic stand-in dataset of ``cfg.synthetic`` into ``cfg.data.data_dir`` (once)."""
    from windplan.data.synthetic import write_synthetic_dataset

    out = Path(cfg.data.data_dir)
    if out.is_dir() and any(out.glob("*.h5")):
        return
    spec = OmegaConf.to_container(cfg.synthetic, resolve=True)
    paths = write_synthetic_dataset(out, seed=cfg.seed, **spec)  # type: ignore[arg-type]
    log.info("wrote %d synthetic shards to %s", len(paths), out)


def set_threads(threads: Any) -> None:
    """``torch.set_num_threads(threads)`` (None: leave torch's choice), refusing anything but a count >= 1."""
    if threads is None:
        return
    import torch

    from windplan.checks import check_number

    torch.set_num_threads(check_number(threads, "threads", minimum=1, integer=True, error=TaskError,
                                       shown=f"threads={threads!r}"))


def noise_aware(model_cfg: DictConfig) -> bool:
    """Whether the model config's loss uses the targets' sampling errors (``noise``, ``unconverged_k``)."""
    return model_cfg.get("noise", "none") != "none" or model_cfg.get("unconverged_k", "keep") != "keep"


def run(cfg: DictConfig) -> dict[str, Any]:
    """Train (``mode=train``) or evaluate (``mode=eval``) the surrogate described by ``cfg``.

    Training fits ``cfg.model`` on ``cfg.data`` with ``cfg.trainer``, then (with
    ``test_after_fit``) tests the best checkpoint on the held-out split. Writes into
    ``cfg.paths.output_dir``: ``checkpoints/best.ckpt`` and ``last.ckpt`` (self-describing,
    see :func:`windplan.model.load_surrogate`), ``surrogate.pt`` (the best checkpoint without optimizer
    state: the file to ship), logger output and ``metrics.json``.

    Returns
    -------
    The final metrics (``val/nl2``, ``val/nl2_u``, ..., ``test/...``) as floats, plus
    ``best_model_path``; for ``mode=eval``, the dict of
    :func:`windplan.tasks.evaluate.evaluate`.
    """
    import lightning as L

    set_threads(cfg.get("threads"))
    if cfg.mode == "eval":
        from windplan.tasks.evaluate import run as run_eval

        return run_eval(cfg)
    if cfg.mode != "train":
        raise TaskError(f"mode must be train or eval, got mode={cfg.mode}")
    if cfg.get("ckpt_path"):  # resuming: refuse an unreadable checkpoint before anything is set up
        from windplan.model.inference import read_checkpoint

        read_checkpoint(cfg.ckpt_path)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    L.seed_everything(cfg.seed, workers=True)
    if cfg.get("synthetic"):
        write_synthetic(cfg)
    multiple = 2 ** (int(cfg.model.depth) - 1)
    datamodule = hydra.utils.instantiate(cfg.data, multiple=multiple, stderr=noise_aware(cfg.model))
    datamodule.setup("fit")
    model = hydra.utils.instantiate(cfg.model, stats=datamodule.stats.as_dict(), dx=datamodule.dx)
    callbacks = _instantiate_all(cfg.get("callbacks"))
    loggers = _instantiate_all(cfg.get("logger"))
    trainer = hydra.utils.instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)
    for lg in loggers:
        lg.log_hyperparams({"config": OmegaConf.to_container(cfg, resolve=True)})
    trainer.fit(model, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))
    metrics = _floats(trainer.callback_metrics)
    best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else ""
    if cfg.get("test_after_fit") and datamodule.split["test"]:
        trainer.test(model, datamodule=datamodule, ckpt_path=best or None, weights_only=True)
        metrics |= _floats(trainer.callback_metrics)
    metrics = {k: v for k, v in metrics.items() if "/" in k}
    result: dict[str, Any] = dict(metrics, best_model_path=str(best))
    if trainer.is_global_zero:
        (out / "metrics.json").write_text(json.dumps(result, indent=2))
        if best:  # the file plan.py ships: description and weights, no optimizer state
            from windplan.model.inference import load_surrogate

            result["surrogate_path"] = str(load_surrogate(best).save(out / "surrogate.pt"))
    log.info("metrics: %s; best checkpoint %s", {k: round(v, 4) for k, v in metrics.items()}, best)
    return result
