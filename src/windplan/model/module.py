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

from windplan.checks import check_number
from windplan.conventions import FIELD_CHANNELS
from windplan.data.stats import NormStats, fields_to_targets, stderr_to_targets, targets_to_fields
from windplan.model.film_unet import FilmUNet
from windplan.model.metrics import channel_nl2
from windplan.model.schema import CHECKPOINT_KEY, describe_checkpoint, normalise_inputs

log = logging.getLogger(__name__)

OptimizerFactory = Callable[[Iterable[torch.nn.Parameter]], torch.optim.Optimizer]

#: Training losses (see :meth:`SurrogateModule._loss`).
LOSSES = ("mse", "relative")
#: How the loss uses the targets' sampling errors (see :meth:`SurrogateModule._noise_weights`).
NOISE = ("none", "inverse_variance")
#: What the loss does with k of a sample that reached its averaging cap unconverged (``converged == 0``).
UNCONVERGED_K = ("keep", "mask")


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
    noise
        ``none``: every fluid cell counts alike. ``inverse_variance``: each cell and channel is weighted by
        ``1 / (1 + (se / noise_tau)^2)``, ``se`` the target's standard error in normalised units (needs
        batches with ``stderr``: data of shard schema v2); see :meth:`_noise_weights`.
    noise_tau
        The error [normalised target units] below which a target's noise stops mattering (the model's
        own error scale); ``inverse_variance`` only.
    unconverged_k
        ``mask``: k of samples flagged ``converged == 0`` (averaging cap reached) does not enter the loss.
    channels_last
        Train in the ``channels_last_3d`` memory layout (oneDNN convolutions skip layout reorders; measured
        by ``bench/training.py``). Not stored as part of the network: inference picks its own.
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
        noise: str = "none",
        noise_tau: float = 0.1,
        unconverged_k: str = "keep",
        channels_last: bool = False,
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
                                   "loss": str(loss), "noise": str(noise), "noise_tau": float(noise_tau),
                                   "unconverged_k": str(unconverged_k), "channels_last": bool(channels_last)})
        if loss not in LOSSES:
            raise ValueError(f"unknown loss {loss!r}; choose one of {LOSSES}")
        if noise not in NOISE or unconverged_k not in UNCONVERGED_K:
            raise ValueError(f"noise must be one of {NOISE} and unconverged_k one of {UNCONVERGED_K}; "
                             f"got {noise!r}, {unconverged_k!r}")
        check_number(noise_tau, "noise_tau", minimum=0, strict=True)
        if self.noise_aware and loss != "mse":
            raise ValueError(f"noise-aware training weights the mse loss; loss={loss!r} takes noise=none")
        self.stats = NormStats.from_dict(stats)
        if self.stats.channels != channels:
            raise ValueError(f"statistics are for channels {self.stats.channels}, the model for {channels}")
        self.net = FilmUNet(in_channels=2, out_channels=len(channels), width=width, depth=depth, emb_dim=emb_dim,
                            max_width=max_width, max_groups=max_groups)
        self.memory_format = torch.channels_last_3d if channels_last else torch.contiguous_format
        self.net.to(memory_format=self.memory_format)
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

    @property
    def noise_aware(self) -> bool:
        """Whether the loss needs each batch's ``stderr`` and ``converged`` (see ``noise``, ``unconverged_k``)."""
        return self.hparams.noise != "none" or self.hparams.unconverged_k != "keep"

    def forward(self, sdf: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """Normalised prediction ``(B, C, X, Y, Z)`` from ``sdf`` ``(B, 1, X, Y, Z)`` [m] and ``speed`` ``(B,)`` [m/s]."""
        x = normalise_inputs(sdf, self.hparams.dx, self.stats).contiguous(memory_format=self.memory_format)
        return self.net(x, speed / self.stats.speed_scale)

    def denormalise(self, pred: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """Normalised ``(B, C, ...)`` at incident speeds ``(B,)`` [m/s] -> physical units (u, v, w [m/s], k [m^2/s^2])."""
        return targets_to_fields(pred, speed, self.stats)

    def normalise(self, fields: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        return fields_to_targets(fields, speed, self.stats)

    # --- steps ---------------------------------------------------------------------------
    def _noise_weights(self, batch: Mapping[str, Any]) -> torch.Tensor | None:
        """Per-cell, per-channel loss weights ``(B, C, X, Y, Z)`` from the targets' sampling errors, or None.

        ``inverse_variance``: ``1 / (1 + (se_n / noise_tau)^2)``. This is the Gaussian likelihood's weight
        ``1 / (tau^2 + se_n^2)`` (a model error of scale ``tau`` plus the target's own noise) scaled to 1 where
        the target is exact: cells the CFD did not pin down (wakes, k near separation) stop dominating the
        loss, and the minimiser is still the mean flow because the weights do not depend on the target's
        value. ``unconverged_k=mask`` zeroes k of samples flagged ``converged == 0``.
        """
        if not self.noise_aware:
            return None
        if "stderr" not in batch:
            raise ValueError("noise-aware training needs batches with the targets' sampling errors: build the data "
                             "module with stderr=True (data of shard schema v2)")
        fields, speed = batch["fields"], batch["speed"]
        w = torch.ones_like(fields)
        if self.hparams.noise == "inverse_variance":
            se_n = stderr_to_targets(batch["stderr"], fields, speed, self.stats)
            w = 1.0 / (1.0 + torch.square(se_n / self.hparams.noise_tau))
        if self.hparams.unconverged_k == "mask" and "k" in self.hparams.channels:
            k = self.hparams.channels.index("k")
            keep = (batch["converged"] != 0).to(w.dtype).view(-1, *([1] * (w.ndim - 1)))
            w = torch.cat([w[:, :k], w[:, k:k + 1] * keep, w[:, k + 1:]], dim=1)
        return w

    def _loss(self, pred_n: torch.Tensor, fields: torch.Tensor, fluid: torch.Tensor, speed: torch.Tensor,
              noise_weights: torch.Tensor | None = None) -> torch.Tensor:
        """The training loss over fluid cells (padding and solids excluded), each channel weighted by
        ``loss_weights`` (normalised to a mean of 1).

        ``mse``: mean squared error of the normalised targets. ``relative``: the mean over samples and
        channels of ``||pred_c - target_c||^2 / (||target_c||^2 + floor_c)`` in physical units, i.e. the
        squared per-sample normalised L2 the model is judged by, per channel; ``floor_c`` (1 % of the
        batch's mean ``||target_c||^2``) keeps near-calm samples from dominating. ``noise_weights``
        (:meth:`_noise_weights`, mse only) make it the weighted mean over cells and channels.
        """
        if self.hparams.loss == "mse":
            err = torch.square(pred_n - self.normalise(fields, speed)) * fluid * self.loss_weights
            if noise_weights is not None:
                return (err * noise_weights).sum() / (noise_weights * fluid).sum().clamp_min(1e-6)
            return err.sum() / (fluid.sum().clamp_min(1.0) * pred_n.shape[1])
        pred = self.denormalise(pred_n, speed)
        err = torch.square((pred - fields) * fluid).flatten(2).sum(-1)  # (B, C)
        ref = torch.square(fields * fluid).flatten(2).sum(-1)
        floor = 1e-2 * ref.mean(dim=0, keepdim=True) + 1e-12
        return (err / (ref + floor) * self.loss_weights.view(1, -1)).mean()

    def training_step(self, batch: dict[str, Any], batch_idx: int) -> torch.Tensor:
        pred_n = self(batch["sdf"], batch["speed"])
        loss = self._loss(pred_n, batch["fields"], batch["fluid"], batch["speed"], self._noise_weights(batch))
        self.log("train/loss", loss, prog_bar=True, batch_size=batch["sdf"].shape[0])
        return loss

    def _evaluate(self, batch: dict[str, Any], stage: str) -> None:
        pred_n = self(batch["sdf"], batch["speed"])
        bsz = batch["sdf"].shape[0]
        self.log(f"{stage}/loss", self._loss(pred_n, batch["fields"], batch["fluid"], batch["speed"],
                                             self._noise_weights(batch)), batch_size=bsz, sync_dist=True)
        pred = self.denormalise(pred_n, batch["speed"]) * batch["fluid"]
        for name, (nl2, valid) in channel_nl2(pred, batch["fields"], batch["fluid"], self.hparams.channels).items():
            n = int(valid.sum())
            # Weighting each batch's mean by its count of valid samples makes the epoch value a per-sample mean.
            value = nl2.sum() / max(n, 1)
            self.log(f"{stage}/{name}", value, batch_size=max(n, 1), prog_bar=name == "nl2" and stage == "val",
                     sync_dist=True)
        if "stderr" in batch:
            self._log_noise_floor(batch, stage)
        if stage == "val" and self._image_batch is None:
            self._image_batch = {"target": batch["fields"][0].detach().cpu(), "pred": pred[0].detach().cpu(),
                                 "fluid": batch["fluid"][0, 0].detach().cpu() > 0}

    def _log_noise_floor(self, batch: dict[str, Any], stage: str) -> None:
        """``<stage>/floor_nl2...``: the error a perfect model would show against these targets (their
        standard errors over their norm), beside the model's ``<stage>/nl2...``."""
        fields, fluid = batch["fields"], batch["fluid"]
        for name, (nl2, valid) in channel_nl2(fields + batch["stderr"], fields, fluid, self.hparams.channels).items():
            n = int(valid.sum())
            self.log(f"{stage}/floor_{name}", nl2.sum() / max(n, 1), batch_size=max(n, 1), sync_dist=True)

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
