"""Projection of backbone features to the decoder's embedding width C."""

from __future__ import annotations

import torch
from torch import nn


#: Kinds of projection (``DecoderConfig.neck``).
NECK_KINDS = ("linear", "conv")


class FeatureProjection(nn.Module):
    """1x1 convolution to ``dim`` channels followed by GroupNorm (``kind="linear"``).

    ``kind="conv"`` makes it a small non-linear neck: a 3x3 convolution to ``dim`` channels, GroupNorm and GELU, then
    a 1x1 convolution and GroupNorm. The single pose query scores each token linearly (Eq. 7's keys); a backbone that
    encodes a joint non-linearly across neighbouring tokens (a heatmap-trained stride-16 level, whose heatmap head
    needs two deconvolutions) gets a trainable non-linearity before those keys. Measured on MobileNetV4-S's stage 2
    it did not help (docs/results/weights.md, fourth round); the default stays ``linear``.

    GroupNorm with ``num_groups`` groups (32 by default, or fewer so that it divides ``dim``) normalises
    over channels per position group and is independent of the batch size, unlike BatchNorm, so frozen
    and streaming (batch of one) use behave the same as training.

    Args:
        in_channels: backbone channels (``Backbone.out_channels``).
        dim: embedding width C.
        num_groups: GroupNorm groups; the largest divisor of ``dim`` not above it is used.
        kind: ``"linear"`` or ``"conv"`` (above).
    """

    def __init__(self, in_channels: int, dim: int, num_groups: int = 32, kind: str = "linear") -> None:
        super().__init__()
        if in_channels < 1 or dim < 1:
            raise ValueError(f"FeatureProjection needs positive channels, got in={in_channels}, dim={dim}")
        if kind not in NECK_KINDS:
            raise ValueError(f"FeatureProjection kind must be one of {NECK_KINDS}, got {kind!r}")
        groups = max(g for g in range(1, min(num_groups, dim) + 1) if dim % g == 0)
        self.in_channels = in_channels
        self.dim = dim
        self.kind = kind
        self.proj = nn.Conv2d(in_channels, dim, kernel_size=1 if kind == "linear" else 3,
                              padding=0 if kind == "linear" else 1)
        self.norm = nn.GroupNorm(groups, dim)
        if kind == "conv":
            self.mix = nn.Sequential(nn.GELU(), nn.Conv2d(dim, dim, kernel_size=1), nn.GroupNorm(groups, dim))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """``(N, in_channels, h, w)`` -> ``(N, dim, h, w)``."""
        if features.ndim != 4 or features.shape[1] != self.in_channels:
            raise ValueError(
                f"FeatureProjection expects (N, {self.in_channels}, h, w), got {tuple(features.shape)}"
            )
        out = self.norm(self.proj(features))
        return self.mix(out) if self.kind == "conv" else out
