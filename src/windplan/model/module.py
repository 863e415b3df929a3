"""LightningModule of the surrogate: normalisation, masked loss, the paper's metric, checkpoints.

The network is built from plain hyper-parameters (``save_hyperparameters``), and the
normalisation statistics, grid spacing and channel names are hyper-parameters too, so a
checkpoint describes itself: :func:`windplan.model.inference.load_surrogate` rebuilds
the model from it alone, without Hydra or the training config.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import lightning as L
import numpy as np
import torch

from windplan.conventions import FIELD_CHANNELS
from windplan.data.stats import NormStats, fields_to_targets, targets_to_fields
from windplan.model.film_unet import FilmUNet
from windplan.model.metrics import channel_nl2
from windplan.model.schema import CHECKPOINT_KEY, describe_checkpoint, normalise_inputs

log = logging.getLogger(__name__)

OptimizerFactory = Callable[[Iterable[torch.nn.Parameter]], torch.optim.Optimizer]

#: Training losses (see :meth:`SurrogateModule._loss`).
LOSSES = ("mse", "relative")


class SurrogateModule(L.LightningModule):
    """FiLM U-Net surrogate trained on normalised targets, evaluated in physical units.

    Parameters
    ----------
    stats
        :meth:`windplan.data.stats.NormStats.as_dict` of the training split.
    dx
        Grid spacing of the training data [m]; the surrogate serves this spacing only.
    width, depth, emb_dim, max_width, max_groups
        Network size (:class:`windplan.model.film_unet.FilmUNet`).
    channels
        Names of the output channels (default u, v, w, k).
    lr, weight_decay
        AdamW settings (paper: lr 1e-4), used when ``optimizer`` is None.
    optimizer
        Optional factory ``params -> Optimizer`` (a Hydra ``_partial_: true`` target); not a
        hyper-parameter, so it is not stored in the checkpoint.
    plateau_patience
        Halve the learning rate after this many epochs without a better ``val/nl2``
        (None: constant learning rate).
    loss_weights
        Per-channel weights of the loss (None: equal); the loss of normalised targets already
        gives each channel the weight of its own variance.
    loss
        ``mse`` (of normalised targets) or ``relative`` (the squared per-sample, per-channel
        normalised L2: the metric itself); see :meth:`_loss`.
    image_every_n_epochs
        Log target / prediction slices of the first validation sample to W&B this often.
    """

    def __init__(
        self,
        stats: Mapping[str, Any],
        dx: float,
        width: int = 8,
        depth: int = 4,
        emb_dim: int = 32,
        max_width: int | None = None,
        max_groups: int = 8,
        channels: Sequence[str] = FIELD_CHANNELS,
        lr: float = 1e-4,
        weight_decay: float = 1e-2,
        optimizer: OptimizerFactory | None = None,
        plateau_patience: int | None = None,
        image_every_n_epochs: int = 1,
        loss_weights: Sequence[float] | None = None,
        loss: str = "mse",
    ) -> None:
        super().__init__()
        # Config containers (a Hydra DictConfig) are turned into builtins, which a weights-only load accepts.
        stats = _plain(stats)
        channels = [str(c) for c in channels]
        self.save_hyperparameters({"stats": stats, "dx": float(dx), "width": int(width), "depth": int(depth),
                                   "emb_dim": int(emb_dim), "max_width": max_width, "max_groups": int(max_groups),
                                   "channels": channels, "lr": float(lr), "weight_decay": float(weight_decay),
                                   "plateau_patience": plateau_patience,
                                   "image_every_n_epochs": int(image_every_n_epochs),
                                   "loss_weights": None if loss_weights is None else [float(w) for w in loss_weights],
                                   "loss": str(loss)})
        if loss not in LOSSES:
            raise ValueError(f"unknown loss {loss!r}; choose one of {LOSSES}")
        self.stats = NormStats.from_dict(stats)
        if self.stats.channels != channels:
            raise ValueError(f"statistics are for channels {self.stats.channels}, the model for {channels}")
        self.net = FilmUNet(in_channels=2, out_channels=len(channels), width=width, depth=depth, emb_dim=emb_dim,
                            max_width=max_width, max_groups=max_groups)
        self.optimizer_factory = optimizer
        weights = torch.ones(len(channels)) if loss_weights is None else torch.tensor([float(w) for w in loss_weights])
        if weights.shape != (len(channels),) or not bool(torch.all(weights >= 0)) or float(weights.sum()) <= 0:
            raise ValueError(f"loss_weights must be {len(channels)} numbers >= 0, not all 0; got {loss_weights!r}")
        self.register_buffer("loss_weights", (weights / weights.mean()).view(1, -1, 1, 1, 1), persistent=False)
        self._image_batch: dict[str, torch.Tensor] | None = None

    # --- the model in physical units -----------------------------------------------------
    @property
    def multiple(self) -> int:
        return self.net.multiple

    def forward(self, sdf: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """Normalised prediction ``(B, C, X, Y, Z)`` from ``sdf`` ``(B, 1, X, Y, Z)`` [m] and ``speed`` ``(B,)`` [m/s]."""
        x = normalise_inputs(sdf, self.hparams.dx, self.stats)
        return self.net(x, speed / self.stats.speed_scale)

    def denormalise(self, pred: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """Normalised ``(B, C, ...)`` at incident speeds ``(B,)`` [m/s] -> physical units (u, v, w [m/s], k [m^2/s^2])."""
        return targets_to_fields(pred, speed, self.stats)

    def normalise(self, fields: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        return fields_to_targets(fields, speed, self.stats)

    # --- steps ---------------------------------------------------------------------------
    def _loss(self, pred_n: torch.Tensor, fields: torch.Tensor, fluid: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """The training loss over fluid cells (padding and solids excluded), each channel weighted by
        ``loss_weights`` (normalised to a mean of 1).

        ``mse``: mean squared error of the normalised targets. ``relative``: the mean over samples and
        channels of ``||pred_c - target_c||^2 / (||target_c||^2 + floor_c)`` in physical units, i.e. the
        squared per-sample normalised L2 the model is judged by, per channel; ``floor_c`` (1 % of the
        batch's mean ``||target_c||^2``) keeps near-calm samples from dominating.
        """
        if self.hparams.loss == "mse":
            err = torch.square(pred_n - self.normalise(fields, speed)) * fluid * self.loss_weights
            return err.sum() / (fluid.sum().clamp_min(1.0) * pred_n.shape[1])
        pred = self.denormalise(pred_n, speed)
        err = torch.square((pred - fields) * fluid).flatten(2).sum(-1)  # (B, C)
        ref = torch.square(fields * fluid).flatten(2).sum(-1)
        floor = 1e-2 * ref.mean(dim=0, keepdim=True) + 1e-12
        return (err / (ref + floor) * self.loss_weights.view(1, -1)).mean()

    def training_step(self, batch: dict[str, Any], batch_idx: int) -> torch.Tensor:
        pred_n = self(batch["sdf"], batch["speed"])
        loss = self._loss(pred_n, batch["fields"], batch["fluid"], batch["speed"])
        self.log("train/loss", loss, prog_bar=True, batch_size=batch["sdf"].shape[0])
        return loss

    def _evaluate(self, batch: dict[str, Any], stage: str) -> None:
        pred_n = self(batch["sdf"], batch["speed"])
        bsz = batch["sdf"].shape[0]
        self.log(f"{stage}/loss", self._loss(pred_n, batch["fields"], batch["fluid"], batch["speed"]), batch_size=bsz,
                 sync_dist=True)
        pred = self.denormalise(pred_n, batch["speed"]) * batch["fluid"]
        for name, (nl2, valid) in channel_nl2(pred, batch["fields"], batch["fluid"], self.hparams.channels).items():
            n = int(valid.sum())
            # Weighting each batch's mean by its count of valid samples makes the epoch value a per-sample mean.
            value = nl2.sum() / max(n, 1)
            self.log(f"{stage}/{name}", value, batch_size=max(n, 1), prog_bar=name == "nl2" and stage == "val",
                     sync_dist=True)
        if stage == "val" and self._image_batch is None:
            self._image_batch = {"target": batch["fields"][0].detach().cpu(), "pred": pred[0].detach().cpu(),
                                 "fluid": batch["fluid"][0, 0].detach().cpu() > 0}

    def validation_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        self._evaluate(batch, "val")

    def test_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        self._evaluate(batch, "test")

    def on_validation_epoch_start(self) -> None:
        self._image_batch = None

    def on_validation_epoch_end(self) -> None:
        sample, self._image_batch = self._image_batch, None
        every = self.hparams.image_every_n_epochs
        if sample is None or self.trainer.sanity_checking or not self.trainer.is_global_zero or every < 1 \
                or self.current_epoch % every:
            return
        from lightning.pytorch.loggers import WandbLogger

        loggers = [lg for lg in self.loggers if isinstance(lg, WandbLogger)]
        if not loggers:
            return
        from windplan.model.figures import figure_to_array, prediction_figure

        fig = prediction_figure(sample["target"].numpy(), sample["pred"].numpy(), sample["fluid"].numpy(),
                                self.hparams.dx, title=f"epoch {self.current_epoch}")
        for lg in loggers:
            lg.log_image(key="val/slices", images=[figure_to_array(fig)], step=self.global_step)

    # --- optimisation --------------------------------------------------------------------
    def configure_optimizers(self) -> Any:
        if self.optimizer_factory is not None:
            opt = self.optimizer_factory(self.parameters())
        else:
            opt = torch.optim.AdamW(self.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)
        if self.hparams.plateau_patience is None:
            return opt
        sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, mode="min", factor=0.5,
                                                           patience=int(self.hparams.plateau_patience))
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "monitor": "val/nl2"}}

    # --- checkpoints ---------------------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        """Plain-data description of the surrogate (:func:`~windplan.model.schema.describe_checkpoint`)."""
        return describe_checkpoint(self.net.config, self.stats, self.hparams.dx, self.hparams.channels)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint[CHECKPOINT_KEY] = self.describe()
        # Lightning stores hyper-parameters as an AttributeDict, which a weights-only load refuses.
        checkpoint["hyper_parameters"] = _plain(dict(checkpoint.get("hyper_parameters", {})))


def _plain(value: Any) -> Any:
    """Dicts, lists and tuples recursively turned into builtin containers of plain values."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
