"""The paper's error metric: per-sample normalised L2 over fluid cells, in physical units."""

from __future__ import annotations

from collections.abc import Sequence

import torch

#: Samples whose target norm is below this (still air: the CFD stage writes exact zeros at
#: speed 0) have no defined relative error and are left out of the average.
MIN_TARGET_NORM = 1e-6


def normalised_l2(pred: torch.Tensor, target: torch.Tensor, fluid: torch.Tensor,
                  channels: list[int] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample ``||target - pred||_2 / ||target||_2`` over the fluid cells of ``channels``.

    Parameters
    ----------
    pred, target
        ``(B, C, X, Y, Z)`` in physical units (u, v, w [m/s], k [m^2/s^2]).
    fluid
        ``(B, 1, X, Y, Z)`` 1 in fluid cells, 0 in solids and padding.
    channels
        Channel indices included in the norm (None: all of them, the paper's overall error,
        which mixes m/s and m^2/s^2 as the paper's stacked output does).

    Returns
    -------
    ``(nl2, valid)``, both ``(B,)``: the error of each sample (0 where not valid) and
    whether its target norm exceeds :data:`MIN_TARGET_NORM`.
    """
    if channels is not None:
        pred, target = pred[:, channels], target[:, channels]
    diff = ((target - pred) * fluid).flatten(1)
    ref = (target * fluid).flatten(1)
    num = torch.linalg.vector_norm(diff.double(), dim=1)
    den = torch.linalg.vector_norm(ref.double(), dim=1)
    valid = den > MIN_TARGET_NORM
    return torch.where(valid, num / den.clamp_min(MIN_TARGET_NORM), torch.zeros_like(num)).float(), valid


def channel_nl2(pred: torch.Tensor, target: torch.Tensor, fluid: torch.Tensor,
                channels: Sequence[str]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """:func:`normalised_l2` overall (``"nl2"``) and of each channel (``"nl2_<c>"`` for ``c`` in ``channels``,
    the names of ``pred``'s channels in order): the metrics training logs and every evaluation reports."""
    return {name: normalised_l2(pred, target, fluid, chans)
            for name, chans in [("nl2", None), *((f"nl2_{c}", [i]) for i, c in enumerate(channels))]}


def nl2_values(pred: torch.Tensor, target: torch.Tensor, fluid: torch.Tensor, channels: Sequence[str]) -> dict[str, float]:
    """:func:`channel_nl2` of one sample as floats, NaN where the target's norm is too small to divide by."""
    return {name: float(nl2[0]) if bool(valid[0]) else float("nan")
            for name, (nl2, valid) in channel_nl2(pred, target, fluid, channels).items()}
