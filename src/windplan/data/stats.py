"""Normalisation statistics of the surrogate, computed on the training split only.

They travel inside every checkpoint as plain floats and lists (so that
``torch.load(..., weights_only=True)`` can read them) and the network sees only
normalised values:

    sdf_n = sdf / sdf_scale,   height_n = z / height_scale,   speed_n = speed / speed_scale,
    target_n[c] = (T_c(target[c] / s_c(U)) - mean[c]) / std[c]     (c in u, v, w, k)

with the **incident-speed scaling** s_c(U) = max(U, SPEED_FLOOR) for the velocities and its
square for k: at these Reynolds numbers bluff-body flow scales with the incident speed, so
the network learns the speed-free shape of the flow and FiLM only the residual effect of
speed (the "mean field scaled by speed" baseline is this scaling applied to the training mean).
``T_c`` is the identity except for k under ``k_transform = "sqrt"`` (:data:`K_TRANSFORMS`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch

from windplan.conventions import FIELD_CHANNELS
from windplan.data.errors import DataError

#: Speeds [m/s] below this scale like it: still-air targets are exact zeros either way.
SPEED_FLOOR = 0.1


#: How k is presented to the network after the speed scaling: ``linear`` (k / U^2) or ``sqrt``
#: (sqrt(k) / U, a velocity scale: k is concentrated in thin shear layers and wakes, its square
#: root is much less skewed).
K_TRANSFORMS = ("linear", "sqrt")


def speed_scale_factors(speed: Any, channels: tuple[str, ...] | list[str] = FIELD_CHANNELS) -> np.ndarray:
    """Per-channel factors ``(B, C)`` of the incident-speed scaling for speeds ``(B,)`` [m/s]:
    ``max(U, SPEED_FLOOR)`` for u, v, w and its square for k."""
    u = np.maximum(np.asarray(speed, dtype=np.float64).reshape(-1), SPEED_FLOOR)
    return np.stack([u**2 if c == "k" else u for c in channels], axis=1)


def _factors(speed: torch.Tensor, like: torch.Tensor, channels: list[str]) -> torch.Tensor:
    f = speed_scale_factors(speed.detach().cpu().numpy(), channels)
    return torch.as_tensor(f, dtype=like.dtype, device=like.device).view(*f.shape, *([1] * (like.ndim - 2)))


def fields_to_targets(fields: torch.Tensor, speed: torch.Tensor, stats: NormStats) -> torch.Tensor:
    """Physical fields ``(B, C, ...)`` (u, v, w [m/s], k [m^2/s^2]) at incident speeds ``(B,)`` [m/s] to the
    network's normalised targets: speed-scaled, k transformed (:data:`K_TRANSFORMS`), standardised."""
    x = fields / _factors(speed, fields, stats.channels)
    if stats.k_transform == "sqrt" and "k" in stats.channels:
        k = stats.channels.index("k")
        x = torch.cat([x[:, :k], torch.sqrt(x[:, k:k + 1].clamp_min(0.0)), x[:, k + 1:]], dim=1)
    mean = torch.as_tensor(stats.mean, dtype=x.dtype, device=x.device).view(1, -1, *([1] * (x.ndim - 2)))
    std = torch.as_tensor(stats.std, dtype=x.dtype, device=x.device).view(1, -1, *([1] * (x.ndim - 2)))
    return (x - mean) / std


def stderr_to_targets(stderr: torch.Tensor, fields: torch.Tensor, speed: torch.Tensor, stats: NormStats) -> torch.Tensor:
    """Standard errors ``(B, C, ...)`` of ``fields`` (physical units) in the units of the normalised targets of
    :func:`fields_to_targets`: divided by the speed scaling and the channel's std. Under the ``sqrt`` k
    transform, k's error is the half-width of ``[sqrt(k - se), sqrt(k + se)]`` (finite at k = 0, where the
    derivative of the square root is not)."""
    factors = _factors(speed, fields, stats.channels)
    x = stderr / factors
    if stats.k_transform == "sqrt" and "k" in stats.channels:
        k = stats.channels.index("k")
        kk = (fields[:, k:k + 1] / factors[:, k:k + 1]).clamp_min(0.0)
        sk = x[:, k:k + 1]
        half = 0.5 * (torch.sqrt(kk + sk) - torch.sqrt((kk - sk).clamp_min(0.0)))
        x = torch.cat([x[:, :k], half, x[:, k + 1:]], dim=1)
    std = torch.as_tensor(stats.std, dtype=x.dtype, device=x.device).view(1, -1, *([1] * (x.ndim - 2)))
    return x / std


def targets_to_fields(targets: torch.Tensor, speed: torch.Tensor, stats: NormStats) -> torch.Tensor:
    """Inverse of :func:`fields_to_targets` (k comes back >= 0 under the ``sqrt`` transform)."""
    mean = torch.as_tensor(stats.mean, dtype=targets.dtype, device=targets.device).view(1, -1, *([1] * (targets.ndim - 2)))
    std = torch.as_tensor(stats.std, dtype=targets.dtype, device=targets.device).view(1, -1, *([1] * (targets.ndim - 2)))
    x = targets * std + mean
    if stats.k_transform == "sqrt" and "k" in stats.channels:
        k = stats.channels.index("k")
        x = torch.cat([x[:, :k], torch.square(x[:, k:k + 1].clamp_min(0.0)), x[:, k + 1:]], dim=1)
    return x * _factors(speed, x, stats.channels)


@dataclass(frozen=True)
class NormStats:
    """Per-channel target statistics and input scales.

    Attributes
    ----------
    mean, std
        Per-channel mean and standard deviation of the targets over fluid cells, in the
        units of :data:`~windplan.conventions.UNITS` (m/s for u, v, w; m^2/s^2 for k).
    sdf_scale
        Standard deviation of the signed distance over fluid cells [m].
    height_scale
        Height of the training grid [m] (nz * dx).
    speed_scale
        Largest incident speed of the training split [m/s] (the conditioning is speed / it).
    speed_min, speed_max
        Range of incident speeds seen in training [m/s]; predictions outside it extrapolate.
    n_samples
        How many training samples the statistics were computed from.
    channels
        Names of the target channels, in order.
    k_transform
        How k is presented to the network (:data:`K_TRANSFORMS`).
    grid
        The training grid ``(X, Y, Z)`` the network saw (samples fitted to it), or None (older
        checkpoints): inference over larger grids slides a window of this size.
    sdf_max
        Per height level ``k`` of the training grid, the ``sdf_quantile`` quantile of the signed distance
        [m] over the training cells at that height, or None (older checkpoints): inference clips its
        inputs to it (:func:`windplan.model.schema.sdf_limits`).
    sdf_min
        The most negative signed distance [m] (deepest inside a building) in training, or None.
    sdf_quantile
        Which quantile ``sdf_max`` is (1: the largest value seen).
    """

    mean: list[float]
    std: list[float]
    sdf_scale: float
    height_scale: float
    speed_scale: float
    speed_min: float
    speed_max: float
    n_samples: int
    channels: list[str] = field(default_factory=lambda: list(FIELD_CHANNELS))
    k_transform: str = "linear"
    grid: list[int] | None = None
    sdf_max: list[float] | None = None
    sdf_min: float | None = None
    sdf_quantile: float | None = None

    def __post_init__(self) -> None:
        if self.k_transform not in K_TRANSFORMS:
            raise DataError(f"unknown k transform {self.k_transform!r}; choose one of {K_TRANSFORMS}")

    def as_dict(self) -> dict[str, Any]:
        """Plain data (floats, ints, lists of them, strings) for a checkpoint."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> NormStats:
        """Inverse of :meth:`as_dict`; raises :class:`DataError` naming a missing or bad entry."""
        try:
            out = cls(mean=[float(v) for v in values["mean"]], std=[float(v) for v in values["std"]],
                      sdf_scale=float(values["sdf_scale"]), height_scale=float(values["height_scale"]),
                      speed_scale=float(values["speed_scale"]), speed_min=float(values["speed_min"]),
                      speed_max=float(values["speed_max"]), n_samples=int(values["n_samples"]),
                      channels=[str(c) for c in values["channels"]],
                      k_transform=str(values.get("k_transform", "linear")),  # older checkpoints: linear
                      grid=_optional(values.get("grid"), int), sdf_max=_optional(values.get("sdf_max"), float),
                      sdf_min=None if values.get("sdf_min") is None else float(values["sdf_min"]),
                      sdf_quantile=None if values.get("sdf_quantile") is None else float(values["sdf_quantile"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"normalisation statistics are incomplete or malformed: {exc!r}") from None
        if len(out.mean) != len(out.channels) or len(out.std) != len(out.channels):
            raise DataError(f"normalisation statistics have {len(out.mean)} means and {len(out.std)} stds "
                            f"for {len(out.channels)} channels")
        if min(out.std) <= 0 or min(out.sdf_scale, out.height_scale, out.speed_scale) <= 0:
            raise DataError(f"normalisation scales must be positive: {out}")
        return out


def _optional(values: Any, kind: type) -> list[Any] | None:
    return None if values is None else [kind(v) for v in values]


#: The quantile of the training signed distance per height level that inference clips to (``NormStats.sdf_max``):
#: on the city plan tile the shipped city model's open-terrain error at 14 m fell from -5.4 % (clipped at the
#: largest training value) to -2.4 % at this quantile, and on an empty tile its error against the CFD from
#: 9.3 % to 6.5 % (docs/surrogate.md); 1 % of the training cells lie beyond it, all far from any building.
SDF_QUANTILE = 0.99


class SdfRange:
    """The signed distance's range over model-frame samples, accumulated one sample at a time: per height level
    a quantile (from every other cell along x and y) and the minimum over every cell."""

    def __init__(self, quantile: float = SDF_QUANTILE) -> None:
        if not 0.0 < float(quantile) <= 1.0:
            raise DataError(f"the signed-distance quantile must be in (0, 1], got {quantile!r}")
        self.quantile = float(quantile)
        self._levels: list[list[np.ndarray]] = []
        self._top = np.full(0, -np.inf)
        self.minimum = np.inf

    def add(self, sdf: np.ndarray) -> None:
        """One ``(nx, ny, nz)`` signed distance [m]."""
        while len(self._levels) < sdf.shape[2]:
            self._levels.append([])
            self._top = np.append(self._top, -np.inf)
        for k in range(sdf.shape[2]):
            self._levels[k].append(np.asarray(sdf[::2, ::2, k], dtype=np.float32).ravel())
        self._top[: sdf.shape[2]] = np.maximum(self._top[: sdf.shape[2]], sdf.max(axis=(0, 1)))
        self.minimum = min(self.minimum, float(sdf.min()))

    def levels(self) -> list[float]:
        """The quantile per height level [m] (the exact maximum for a quantile of 1)."""
        if self.quantile >= 1.0:
            return [float(v) for v in self._top]
        return [float(np.quantile(np.concatenate(v), self.quantile)) for v in self._levels]


def compute_stats(samples: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray, float]], dx: float,
                  k_transform: str = "linear", grid: Sequence[int] | None = None,
                  sdf_quantile: float = SDF_QUANTILE) -> NormStats:
    """Statistics of model-frame samples ``(sdf, fields, fluid, speed)``, accumulated in float64.

    ``sdf`` and ``fluid`` are ``(nx, ny, nz)``, ``fields`` ``(4, nx, ny, nz)``, ``speed`` [m/s].
    Targets are divided by :func:`speed_scale_factors` first (and k transformed by
    ``k_transform``). A channel that is constant over the fluid cells (e.g. all speeds 0)
    gets std 1, so that normalising never divides by zero. ``grid`` (the training grid) is
    recorded as it is; the range of the signed distance (its ``sdf_quantile`` quantile per height
    level, its minimum) is taken over the cells of the samples (:class:`SdfRange`).
    """
    if k_transform not in K_TRANSFORMS:
        raise DataError(f"unknown k transform {k_transform!r}; choose one of {K_TRANSFORMS}")
    k_index = FIELD_CHANNELS.index("k")
    n = 0
    cells = 0
    s1 = np.zeros(len(FIELD_CHANNELS))
    s2 = np.zeros(len(FIELD_CHANNELS))
    sdf1 = sdf2 = 0.0
    speeds: list[float] = []
    height = 0.0
    sdf_range = SdfRange(sdf_quantile)
    for sdf, fields, fluid, speed in samples:
        sdf_range.add(sdf)
        vals = fields[:, fluid].astype(np.float64) / speed_scale_factors(speed)[0][:, None]
        if k_transform == "sqrt":
            vals[k_index] = np.sqrt(np.maximum(vals[k_index], 0.0))
        d = sdf[fluid].astype(np.float64)
        cells += vals.shape[1]
        s1 += vals.sum(axis=1)
        s2 += np.square(vals).sum(axis=1)
        sdf1 += d.sum()
        sdf2 += np.square(d).sum()
        speeds.append(float(speed))
        height = max(height, sdf.shape[2] * dx)
        n += 1
    if n == 0 or cells == 0:
        raise DataError("cannot compute normalisation statistics: the training split has no fluid cells")
    mean = s1 / cells
    var = np.maximum(s2 / cells - mean**2, 0.0)
    std = np.where(var > 1e-12, np.sqrt(var), 1.0)
    sdf_mean = sdf1 / cells
    sdf_std = float(np.sqrt(max(sdf2 / cells - sdf_mean**2, 0.0)))
    speed_max = max(speeds)
    return NormStats(mean=[float(v) for v in mean], std=[float(v) for v in std],
                     sdf_scale=sdf_std if sdf_std > 1e-6 else float(dx), height_scale=float(height),
                     speed_scale=speed_max if speed_max > 0 else 1.0, speed_min=min(speeds),
                     speed_max=speed_max, n_samples=n, k_transform=k_transform,
                     grid=None if grid is None else [int(g) for g in grid], sdf_max=sdf_range.levels(),
                     sdf_min=sdf_range.minimum, sdf_quantile=sdf_range.quantile)
