"""``python train.py mode=eval ckpt_path=...``: held-out error of a surrogate, against baselines.

Reports the paper's per-sample normalised L2 error (overall and per channel) on a held-out
split of the same geometry split as training, and the same metric for three baselines
that need no network:

``zero``          predict still air;
``train_mean``    the per-cell mean of the training fields (model frame);
``scaled_mean``   the per-cell mean of the training fields divided by their incident speed
                  (velocities by U, TKE by U^2), multiplied back by the sample's speed:
                  the flow of a Reynolds-number-independent city.

Beside them, the targets' own noise (samples of shard schema v2 carry the standard error of
every cell's time average):

``noise_floor``     ``||se|| / ||target||`` over the fluid: the error a perfect model (the exact
                    mean flow) would show against these noisy targets;
``model_vs_mean``   ``sqrt(max(nl2^2 - floor^2, 0))`` per sample: the model's error against the
                    mean flow itself, estimated by removing the targets' noise (exact in
                    expectation when the model's error and the sampling noise are independent).

Schema-v1 samples (dataset-v2) have no errors: both are NaN there, and eval.md says so. The
checkpoint plays no part in them: one trained with or without sampling errors is evaluated alike.

Writes ``eval.json`` (summary), ``eval.md`` (a table for the model card),
``per_sample.csv`` and ``prediction.png`` (target / prediction / error of one sample).
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from windplan.data.dataset import read_model_frame, read_model_frame_sample
from windplan.data.transforms import fit_grid, unfit_grid
from windplan.errors import plain, plural
from windplan.model.inference import Surrogate, load_surrogate
from windplan.model.metrics import nl2_values
from windplan.tasks.cli import TaskError

log = logging.getLogger(__name__)

BASELINES: tuple[str, ...] = ("zero", "train_mean", "scaled_mean")
#: Rows about the targets' sampling noise (see the module docstring).
NOISE_ROWS: tuple[str, ...] = ("noise_floor", "model_vs_mean")


def _speed_powers(n_channels: int, channels: list[str]) -> np.ndarray:
    """How each channel scales with incident speed: U for velocities, U^2 for TKE."""
    return np.array([2.0 if c == "k" else 1.0 for c in channels[:n_channels]]).reshape(-1, 1, 1, 1)


def mean_fields(datamodule: Any, max_samples: int, channels: list[str], seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell mean training fields ``(C, X, Y, Z)`` on the data module's grid: plain, and per unit speed."""
    train = datamodule.split["train"]
    if len(train) > max_samples:
        train = [train[i] for i in np.sort(np.random.default_rng(seed).choice(len(train), max_samples, replace=False))]
    grid = datamodule.grid
    total = np.zeros((len(channels), *grid))
    scaled = np.zeros_like(total)
    n_scaled = 0
    power = _speed_powers(len(channels), channels)
    for ref in train:
        _, fields, _ = read_model_frame(ref)
        f = fit_grid(fields, grid, 0.0).astype(np.float64)
        total += f
        if ref.speed > 0:
            scaled += f / ref.speed**power
            n_scaled += 1
    return (total / len(train)).astype(np.float32), (scaled / max(n_scaled, 1)).astype(np.float32)


def _nl2_row(pred: np.ndarray, target: np.ndarray, fluid: np.ndarray, channels: list[str]) -> dict[str, float]:
    p, t = torch.from_numpy(pred)[None], torch.from_numpy(target)[None]
    m = torch.from_numpy(fluid.astype(np.float32))[None, None]
    return nl2_values(p, t, m, channels)


def evaluate(surrogate: Surrogate, datamodule: Any, split: str = "test", figure_sample: int = 0,
             baseline_samples: int = 256, out_dir: Path | None = None) -> dict[str, Any]:
    """Held-out normalised L2 of ``surrogate`` and of the baselines on ``split`` of ``datamodule``.

    Returns ``{"split", "n_samples", "model": {nl2, nl2_u, ...}, "zero": {...},
    "train_mean": {...}, "scaled_mean": {...}}``, each metric the mean over the samples
    where it is defined (still-air samples have no relative error).
    """
    datamodule.prepare_split()
    channels = surrogate.channels
    refs = datamodule.dataset(split, augment=False).refs
    mean, per_speed = mean_fields(datamodule, baseline_samples, channels, seed=datamodule.seed)
    power = _speed_powers(len(channels), channels)
    rows: list[dict[str, Any]] = []
    for i, ref in enumerate(refs):
        sample = read_model_frame_sample(ref, stderr=True)
        sdf, target, fluid = sample.sdf, sample.fields, sample.fluid
        pred = surrogate.predict_model_frame(sdf, ref.speed) * fluid
        candidates = {"model": pred, "zero": np.zeros_like(target),
                      "train_mean": unfit_grid(mean, ref.grid) * fluid,
                      "scaled_mean": unfit_grid(per_speed, ref.grid) * ref.speed**power * fluid}
        for name, p in candidates.items():
            rows.append({"sample": ref.label, "family": ref.family, "speed": ref.speed, "predictor": name,
                         **_nl2_row(p.astype(np.float32), target, fluid, channels)})
        model_row = rows[-len(candidates)]
        if sample.stderr is None:
            floor = {k: float("nan") for k in model_row if k.startswith("nl2")}
        else:  # ||target - (target + se)|| / ||target|| = ||se|| / ||target||
            floor = _nl2_row((target + sample.stderr * fluid).astype(np.float32), target, fluid, channels)
        rows.append({**model_row, "predictor": "noise_floor", **floor})
        rows.append({**model_row, "predictor": "model_vs_mean",
                     **{k: float(np.sqrt(max(model_row[k] ** 2 - v ** 2, 0.0))) for k, v in floor.items()}})
        if out_dir is not None and i == figure_sample:
            from windplan.model.figures import prediction_figure

            fig = prediction_figure(target, pred, fluid, surrogate.dx,
                                    title=f"{ref.label}, U = {ref.speed:.2f} m/s (model frame)")
            fig.savefig(out_dir / "prediction.png", dpi=110)
    keys = ["nl2", *(f"nl2_{c}" for c in channels)]

    def means(predictor: str, family: str | None = None) -> dict[str, float]:
        vals = np.array([[r[k] for k in keys] for r in rows
                         if r["predictor"] == predictor and family in (None, r["family"])], dtype=float)
        return {k: (float(np.nanmean(vals[:, j])) if np.isfinite(vals[:, j]).any() else float("nan"))
                for j, k in enumerate(keys)}

    summary: dict[str, Any] = {"split": split, "n_samples": len(refs),
                               "n_with_errors": sum(r.has_stderr for r in refs)}
    for name in ("model", *BASELINES, *NOISE_ROWS):
        summary[name] = means(name)
    # per geometry family: where a model generalises and where not
    summary["families"] = {fam: {"n_samples": sum(r.family == fam for r in refs), "model": means("model", fam),
                                 "scaled_mean": means("scaled_mean", fam), "noise_floor": means("noise_floor", fam)}
                           for fam in sorted({r.family for r in refs})}
    if out_dir is not None:
        (out_dir / "eval.json").write_text(json.dumps(summary, indent=2))
        with open(out_dir / "per_sample.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        lines = [(f"Held-out split `{split}`: {plural(len(refs), 'sample')}; mean per-sample normalised L2 error "
                  f"(fluid cells, physical units)."), "", "| predictor | " + " | ".join(keys) + " |",
                 "|---|" + "---|" * len(keys)]
        lines += [f"| {name} | " + " | ".join(f"{summary[name][k]:.4f}" for k in keys) + " |"
                  for name in ("model", *BASELINES, *NOISE_ROWS)]
        with_errors = summary["n_with_errors"]
        lines += ["", "noise_floor: the error of the exact mean flow against these targets (their sampling error); "
                      "model_vs_mean: the model's error against the mean flow, the targets' noise removed. "
                      + (f"Only {with_errors} of {len(refs)} samples carry sampling errors; the rest (shard schema v1) "
                         f"are left out of both." if 0 < with_errors < len(refs) else
                         "No sample carries sampling errors (shard schema v1): both are unknown (nan)."
                         if with_errors == 0 else "")]
        lines += ["", "Per geometry family (model / speed-scaled mean baseline / noise floor, overall nl2):", "",
                  "| family | samples | " + " | ".join(keys) + " | baseline nl2 | noise floor nl2 |",
                  "|---|---|" + "---|" * (len(keys) + 2)]
        lines += [f"| {fam} | {v['n_samples']} | " + " | ".join(f"{v['model'][k]:.4f}" for k in keys)
                  + f" | {v['scaled_mean']['nl2']:.4f} | {v['noise_floor']['nl2']:.4f} |"
                  for fam, v in summary["families"].items()]
        (out_dir / "eval.md").write_text("\n".join(lines) + "\n")
    return summary


def run(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate ``cfg.ckpt_path`` on ``cfg.eval.split`` of ``cfg.data`` (same split seed as training).

    The checkpoint's own statistics are used (nothing is recomputed from the data), and
    its grid spacing must match the data's.
    """
    import hydra

    if not cfg.get("ckpt_path"):
        raise TaskError("mode=eval needs ckpt_path=/path/to/checkpoint.ckpt")
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    surrogate = load_surrogate(cfg.ckpt_path)
    datamodule = hydra.utils.instantiate(cfg.data, multiple=surrogate.net.multiple, stats=surrogate.stats.as_dict(),
                                         augment=False)
    datamodule.prepare_split()
    if not np.isclose(datamodule.dx, surrogate.dx):
        raise TaskError(f"{cfg.ckpt_path} was trained at {plain(surrogate.dx)} m but {cfg.data.data_dir} has "
                        f"{plain(datamodule.dx)} m cells")
    splits = cfg.eval.split
    if isinstance(splits, str):
        return _evaluate_split(surrogate, datamodule, cfg, splits, out)
    # several splits (e.g. [test, heldout]): one sub-directory each, and all summaries in eval.json
    summaries = {}
    for split in splits:
        (out / split).mkdir(exist_ok=True)
        summaries[split] = _evaluate_split(surrogate, datamodule, cfg, split, out / split)
    (out / "eval.json").write_text(json.dumps(summaries, indent=2))
    return summaries


def _evaluate_split(surrogate: Surrogate, datamodule: Any, cfg: DictConfig, split: str, out: Path) -> dict[str, Any]:
    summary = evaluate(surrogate, datamodule, split=split, figure_sample=cfg.eval.sample,
                       baseline_samples=cfg.eval.baseline_samples, out_dir=out)
    log.info("%s split: %s", split, {name: round(summary[name]["nl2"], 4) for name in ("model", *BASELINES, *NOISE_ROWS)})
    return summary
