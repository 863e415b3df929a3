"""FiLM-conditioned 3D U-Net: signed distance (+ height) and incident speed -> u, v, w, k.

The paper's surrogate: a 3D U-Net over the 256 x 256 x 80 volume with
Feature-wise Linear Modulation on the incident speed, 9.9 x 10^7 parameters. ``depth``
counts resolution levels, so a network of depth ``d`` halves the grid ``d - 1`` times and
takes grids whose every axis is a multiple of ``2 ** (depth - 1)``
(:attr:`FilmUNet.multiple`); the paper grid's nz = 80 needs depth <= 5 unpadded, and is
padded to 96 at depth 6.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from windplan.errors import WindplanError
from windplan.model.blocks import Down, ResBlock, SpeedEmbedding, Up, group_count

#: Named sizes. ``paper`` matches the paper's 9.9e7 parameters; ``cpu_small`` trains on 2 CPU cores.
PRESETS: dict[str, dict[str, int]] = {
    "paper": {"width": 36, "depth": 6, "emb_dim": 128, "max_width": 720},
    "cpu_small": {"width": 8, "depth": 4, "emb_dim": 32},
}


class GridError(WindplanError, ValueError):
    """A grid the network cannot take (not a multiple of its downsampling factor)."""


class FilmUNet(nn.Module):
    """3D U-Net with FiLM conditioning on the incident speed.

    Parameters
    ----------
    in_channels
        Input channels (2: normalised signed distance and height above ground).
    out_channels
        Output channels (4: normalised u, v, w, k).
    width
        Channels of the first level; level ``l`` has ``width * 2**l``, capped at ``max_width``.
    depth
        Resolution levels (>= 1); the grid is halved ``depth - 1`` times.
    emb_dim
        Size of the speed embedding fed to every FiLM layer.
    max_width
        Cap on the channels of the deepest levels (None: no cap).
    max_groups
        Largest GroupNorm group count (the largest divisor of the width up to it is used).

    Shapes
    ------
    ``forward(x (B, in_channels, X, Y, Z), speed (B,)) -> (B, out_channels, X, Y, Z)``
    with X, Y, Z multiples of :attr:`multiple`.
    """

    def __init__(self, in_channels: int = 2, out_channels: int = 4, width: int = 8, depth: int = 4,
                 emb_dim: int = 32, max_width: int | None = None, max_groups: int = 8) -> None:
        super().__init__()
        if depth < 1 or width < 1:
            raise ValueError(f"depth and width must be >= 1, got depth={depth}, width={width}")
        self.config: dict[str, Any] = {"in_channels": in_channels, "out_channels": out_channels, "width": width,
                                       "depth": depth, "emb_dim": emb_dim, "max_width": max_width,
                                       "max_groups": max_groups}
        widths = [width * 2**level for level in range(depth)]
        if max_width is not None:
            widths = [min(w, max_width) for w in widths]
        self.widths = widths
        self.embed = SpeedEmbedding(emb_dim)
        self.stem = nn.Conv3d(in_channels, widths[0], 3, padding=1)
        self.encoder = nn.ModuleList(ResBlock(widths[l], widths[l], emb_dim, max_groups) for l in range(depth))
        self.down = nn.ModuleList(Down(widths[l], widths[l + 1]) for l in range(depth - 1))
        self.up = nn.ModuleList(Up(widths[l + 1], widths[l]) for l in range(depth - 1))
        self.decoder = nn.ModuleList(ResBlock(2 * widths[l], widths[l], emb_dim, max_groups) for l in range(depth - 1))
        self.head = nn.Sequential(nn.GroupNorm(group_count(widths[0], max_groups), widths[0]), nn.SiLU(),
                                  nn.Conv3d(widths[0], out_channels, 1))

    @property
    def multiple(self) -> int:
        """Every grid axis must be a multiple of this (``2 ** (depth - 1)``)."""
        return 2 ** (len(self.widths) - 1)

    def check_grid(self, shape: tuple[int, ...]) -> None:
        """Raise :class:`GridError` if the spatial ``shape`` (X, Y, Z) cannot pass through the network."""
        m = self.multiple
        if len(shape) != 3 or any(n <= 0 or n % m for n in shape):
            raise GridError(f"grid {tuple(shape)} cannot pass through a depth-{len(self.widths)} U-Net: every axis "
                            f"must be a positive multiple of {m}; pad it with windplan.data.fit_grid to "
                            f"{tuple(-(-n // m) * m for n in shape)}")

    def forward(self, x: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        if x.ndim != 5 or x.shape[1] != self.config["in_channels"]:
            raise GridError(f"input must be (B, {self.config['in_channels']}, X, Y, Z), got {tuple(x.shape)}")
        self.check_grid(tuple(x.shape[2:]))
        emb = self.embed(speed)
        h = self.stem(x)
        skips = []
        for level, block in enumerate(self.encoder):
            h = block(h, emb)
            if level < len(self.down):
                skips.append(h)
                h = self.down[level](h)
        for level in reversed(range(len(self.up))):
            h = self.up[level](h)
            h = self.decoder[level](torch.cat([h, skips[level]], dim=1), emb)
        return self.head(h)


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
