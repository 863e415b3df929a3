"""Building blocks of the FiLM-conditioned 3D U-Net: speed embedding, FiLM, residual conv block.

Tensors are ``(batch, channels, X, Y, Z)`` in model-frame axis order (x along the wind,
z up). The conditioning is the incident speed normalised by the training statistics.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def group_count(channels: int, max_groups: int = 8) -> int:
    """The largest number of GroupNorm groups <= ``max_groups`` that divides ``channels``."""
    return max(g for g in range(1, max_groups + 1) if channels % g == 0)


class SpeedEmbedding(nn.Module):
    """Normalised incident speed ``(B,)`` -> embedding ``(B, dim)``: Fourier features, then an MLP.

    Fourier features let a small MLP represent the strongly non-linear dependence of the
    flow on speed (separation, wake length) without a huge first layer.
    """

    def __init__(self, dim: int, n_frequencies: int = 8) -> None:
        super().__init__()
        self.register_buffer("frequencies", math.pi * 2.0 ** torch.arange(n_frequencies, dtype=torch.float32) / 2,
                             persistent=False)
        self.mlp = nn.Sequential(nn.Linear(2 * n_frequencies + 1, dim), nn.SiLU(), nn.Linear(dim, dim))

    def forward(self, speed: torch.Tensor) -> torch.Tensor:
        s = speed.reshape(-1, 1).to(self.frequencies.dtype)
        arg = s * self.frequencies
        return self.mlp(torch.cat([s, torch.sin(arg), torch.cos(arg)], dim=1))


class FiLM(nn.Module):
    """Feature-wise linear modulation of normalised features: ``h * (1 + scale) + shift``.

    ``scale`` and ``shift`` ``(B, C)`` are a linear projection of the conditioning
    embedding; the projection starts at zero, so an untrained FiLM layer is the identity
    and the network first learns the geometry's effect, then the speed's.
    """

    def __init__(self, channels: int, emb_dim: int) -> None:
        super().__init__()
        self.proj = nn.Linear(emb_dim, 2 * channels)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, h: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        scale, shift = self.proj(emb).chunk(2, dim=1)
        view = (h.shape[0], h.shape[1]) + (1,) * (h.ndim - 2)
        return h * (1.0 + scale.reshape(view)) + shift.reshape(view)


class ResBlock(nn.Module):
    """Two 3x3x3 convolutions with GroupNorm, SiLU and FiLM, plus a residual connection.

    ``x -> conv(SiLU(GN(x))) -> FiLM(GN(.)) -> conv(SiLU(.)) + shortcut(x)``, the
    pre-activation layout of pdearena's FiLM residual block; the shortcut is a 1x1x1
    convolution when the width changes.
    """

    def __init__(self, in_channels: int, out_channels: int, emb_dim: int, max_groups: int = 8) -> None:
        super().__init__()
        self.norm1 = nn.GroupNorm(group_count(in_channels, max_groups), in_channels)
        self.conv1 = nn.Conv3d(in_channels, out_channels, 3, padding=1)
        self.norm2 = nn.GroupNorm(group_count(out_channels, max_groups), out_channels)
        self.film = FiLM(out_channels, emb_dim)
        self.conv2 = nn.Conv3d(out_channels, out_channels, 3, padding=1)
        self.act = nn.SiLU()
        self.shortcut = nn.Identity() if in_channels == out_channels else nn.Conv3d(in_channels, out_channels, 1)

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        h = self.conv1(self.act(self.norm1(x)))
        h = self.film(self.norm2(h), emb)
        h = self.conv2(self.act(h))
        return h + self.shortcut(x)


class Down(nn.Module):
    """Halve every spatial axis with a strided 2x2x2 convolution (learned, unlike pooling)."""

    def __init__(self, channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv = nn.Conv3d(channels, out_channels, 2, stride=2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


class Up(nn.Module):
    """Double every spatial axis with a 2x2x2 transposed convolution."""

    def __init__(self, channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv = nn.ConvTranspose3d(channels, out_channels, 2, stride=2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)
