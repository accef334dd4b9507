"""Holistic pose query encoders (Sec. 3.2.1, Eq. 6): one token per frame, ``(B, T, C)``.

``headset`` encodes the headset pose in a form that is invariant to where in the room the user stands and which way
they face: the headset's orientation relative to its own gravity-aligned yaw frame (pitch and roll, as a 6D rotation),
its height above the floor (world up-coordinate, m), and its rigid motion since the previous frame expressed in the
previous headset frame (translation in m and 6D rotation), plus a flag saying whether a previous frame exists. All of
these are unchanged when the whole world is rotated about the vertical axis and shifted horizontally.

:func:`headset_pose_features` writes the two rigid products out (the yaw frame's rotation has only two free
entries, and only the first two rows of each rotation enter the 6D features) instead of building, inverting and
multiplying 4x4 transforms: the same numbers in a third of the ops, which matters once per streamed frame.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from epfv2_zoo.layers.mlp import MLP
from epfv2_zoo.models.config import QueryConfig

Tensor = torch.Tensor

#: Length of :func:`headset_pose_features`' output.
HEADSET_FEATURE_DIM = 6 + 1 + 3 + 6 + 1


def headset_pose_features(world_from_headset: Tensor, previous: Tensor | None = None,
                          has_previous: Tensor | None = None) -> Tensor:
    """Yaw- and floor-position-invariant features of headset poses, ``(B, T, 17)``.

    Args:
        world_from_headset: ``(B, T, 4, 4)`` headset poses (m). Frame t's motion is taken relative to frame t - 1.
        previous: ``(B, 4, 4)`` pose of the frame before the first one (streaming), or None.
        has_previous: ``(B,)`` bool/float, whether ``previous`` is meaningful (ignored if ``previous`` is None).

    Returns:
        ``[rot6d(yaw_from_headset) (6), height (1), prev_from_current translation (3), rot6d (6), has_prev (1)]``.
    """
    b, t = world_from_headset.shape[:2]
    w = world_from_headset
    rot, pos = w[..., :3, :3], w[..., :3, 3]
    # The yaw frame (epfv2_zoo.geometry.transforms.yaw_frame): the forward axis projected on the floor, or, looking
    # straight up or down, the headset's -up / +up axis.
    forward = rot[..., :, 2]
    horiz = forward[..., ::2]  # (x, z)
    alt = -rot[..., ::2, 1] * torch.sign(forward[..., 1:2])
    horiz = torch.where(horiz.norm(dim=-1, keepdim=True) < 1e-6, alt, horiz)
    horiz = horiz / horiz.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    fx, fz = horiz[..., :1], horiz[..., 1:]
    # yaw_from_headset = R_yaw^T R with R_yaw's columns (fz, 0, -fx), (0, 1, 0), (fx, 0, fz): its first two rows.
    orient = torch.cat([fz * rot[..., 0, :] - fx * rot[..., 2, :], rot[..., 1, :]], dim=-1)
    height = pos[..., 1:2]
    first = torch.zeros_like(height[:, :1]) if previous is None else (
        torch.ones_like(height[:, :1]) if has_previous is None else has_previous.to(w.dtype)[:, None, None])
    flag = torch.cat([first, torch.ones_like(height[:, 1:])], dim=1)  # (B, T, 1)
    prev = torch.cat([w[:, :1] if previous is None else previous[:, None], w[:, :-1]], dim=1)
    # prev_from_current = R_p^T [R | t - t_p]: its translation and the first two rows of its rotation.
    rel = prev[..., :3, :3].transpose(-1, -2) @ (w[..., :3, :] - F.pad(prev[..., :3, 3:], (3, 0)))  # (B, T, 3, 4)
    motion = torch.cat([rel[..., 3], rel[..., :2, :3].reshape(b, t, 6)], dim=-1)
    # Where there is no previous frame the motion is set to the identity, so it carries no information.
    motion = torch.where(flag > 0.5, motion, _identity_motion(w.dtype, w.device))
    return torch.cat([orient, height, motion, flag], -1)


#: Motion features of no motion: zero translation and the identity's 6D rotation.
_IDENTITY_MOTION = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
_IDENTITY_CACHE: dict = {}


def _identity_motion(dtype: torch.dtype, device) -> Tensor:
    hit = _IDENTITY_CACHE.get((dtype, device))
    if hit is None:
        with torch.inference_mode(False):  # usable by autograd later even if first made in inference mode
            hit = _IDENTITY_CACHE[(dtype, device)] = torch.tensor(_IDENTITY_MOTION, dtype=dtype, device=device)
    return hit


class PoseQuery(nn.Module):
    """Builds the per-frame query token ``(B, T, C)`` from the configured auxiliary information."""

    def __init__(self, cfg: QueryConfig, dim: int, num_views: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.dim = dim
        if cfg.kind == "headset":
            self.encoder = MLP(HEADSET_FEATURE_DIM, cfg.hidden_dim, dim, num_layers=2)
        elif cfg.kind == "learned":
            self.embedding = nn.Parameter(torch.randn(dim) * 0.02)
        elif cfg.kind == "image":
            self.encoder = MLP(num_views * dim, cfg.hidden_dim, dim, num_layers=2)
        else:
            raise ValueError(f"unknown query kind {cfg.kind!r}; expected 'headset', 'learned' or 'image'")
        self.identity = MLP(cfg.identity_dim, cfg.hidden_dim, dim, num_layers=2) if cfg.identity_dim > 0 else None

    @property
    def needs_headset_pose(self) -> bool:
        return self.cfg.kind == "headset"

    def forward(self, features: Tensor, world_from_headset: Tensor | None = None, subject: Tensor | None = None,
                previous: Tensor | None = None, has_previous: Tensor | None = None) -> Tensor:
        """Query tokens ``(B, T, C)``.

        Args:
            features: projected image features ``(B, T, V, L, C)`` (used by the ``image`` kind).
            world_from_headset: ``(B, T, 4, 4)`` (required by the ``headset`` kind).
            subject: ``(B, identity_dim)`` identity metadata, required when ``identity_dim > 0``.
            previous, has_previous: see :func:`headset_pose_features` (streaming).
        """
        b, t = features.shape[:2]
        if self.cfg.kind == "headset":
            if world_from_headset is None:
                raise ValueError("this model's query is built from the headset pose: pass world_from_headset (B, T, 4, 4)")
            q = self.encoder(headset_pose_features(world_from_headset, previous, has_previous).to(features.dtype))
        elif self.cfg.kind == "learned":
            q = self.embedding.expand(b, t, self.dim)
        else:
            q = self.encoder(features.mean(dim=3).flatten(2))
        if self.identity is not None:
            self.check_subject(subject, b)
            q = q + self.identity(subject.to(q.dtype))[:, None]
        return q

    def check_subject(self, subject: Tensor | None, batch: int) -> None:
        """``ValueError`` unless ``subject`` is the ``(batch, identity_dim)`` metadata this query takes (None when it
        takes none; a compiled tracker checks it before its graph)."""
        if self.identity is not None and (subject is None or subject.shape != (batch, self.cfg.identity_dim)):
            got = None if subject is None else tuple(subject.shape)
            raise ValueError(f"this model takes identity metadata subject of shape ({batch}, {self.cfg.identity_dim}), "
                             f"got {got}")
