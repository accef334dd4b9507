"""The batch contract: one typed container that every dataset yields and every model consumes.

Shapes (B = batch, T = frames, V = views, J = joints, C = image channels):

* ``images``: ``(B, T, V, C, H, W)`` float in [0, 1]; C = 1 for monochrome headsets.
* ``rig``: :class:`~epfv2_zoo.geometry.rig.RigBatch` — per sample and view the camera model, its parameters, image size and
  ``headset_from_camera`` ``(B, V, 4, 4)``. The rig travels with the batch so one model can serve several headsets.
* ``world_from_headset``: ``(B, T, 4, 4)``, metres; ``None`` where no headset pose exists (Ego4View).
* ``joints_world`` / ``joints_headset``: ``(B, T, J, 3)`` metres (labels; ``None`` for unlabeled data).
* ``joints_2d`` / ``visibility``: ``(B, T, V, J, 2)`` pixels and ``(B, T, V, J)`` bool.
* ``joint_valid``: ``(B, T, J)`` bool — which labels count in losses and metrics.
* ``frame_valid``: ``(B, T)`` bool — padded or excluded frames are False.
* ``body_scales``: ``(B, J)`` optional per-bone scales (1 = the skeleton's rest length).
* ``subject``: ``(B, K)`` optional identity metadata (e.g. height in metres), fed to identity-conditioned queries.
* ``sequence_ids``: list of B strings; ``frame_indices``: ``(B, T)`` long.

Units are metres; frames follow :mod:`epfv2_zoo.geometry.transforms`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any

import torch

from epfv2_zoo.geometry.rig import RigBatch

Tensor = torch.Tensor

#: Label fields removed by :meth:`EgoBatch.without_labels`.
LABEL_FIELDS = ("joints_world", "joints_headset", "joints_2d", "visibility", "joint_valid", "body_scales")


@dataclass
class EgoBatch:
    """A batch of egocentric clips with optional labels (see the module docstring for shapes)."""

    images: Tensor
    rig: RigBatch
    world_from_headset: Tensor | None = None
    joints_world: Tensor | None = None
    joints_headset: Tensor | None = None
    joints_2d: Tensor | None = None
    visibility: Tensor | None = None
    joint_valid: Tensor | None = None
    frame_valid: Tensor | None = None
    body_scales: Tensor | None = None
    subject: Tensor | None = None
    sequence_ids: list[str] = field(default_factory=list)
    frame_indices: Tensor | None = None

    def __post_init__(self) -> None:
        if self.images.dim() != 6:
            raise ValueError(f"images must be (B, T, V, C, H, W), got shape {tuple(self.images.shape)}")
        b, t, v = self.images.shape[:3]
        if self.rig.headset_from_camera.shape[:2] != (b, v):
            raise ValueError(
                f"rig has {tuple(self.rig.headset_from_camera.shape[:2])} (batch, views) but images have ({b}, {v})"
            )
        expect = {
            "world_from_headset": (b, t, 4, 4),
            "joints_world": (b, t, None, 3),
            "joints_headset": (b, t, None, 3),
            "joints_2d": (b, t, v, None, 2),
            "visibility": (b, t, v, None),
            "joint_valid": (b, t, None),
            "frame_valid": (b, t),
            "frame_indices": (b, t),
        }
        for name, shape in expect.items():
            value = getattr(self, name)
            if value is None:
                continue
            if value.dim() != len(shape) or any(s is not None and s != d for s, d in zip(shape, value.shape)):
                pretty = tuple("J" if s is None else s for s in shape)
                raise ValueError(f"{name} must have shape {pretty}, got {tuple(value.shape)}")

    @property
    def batch_size(self) -> int:
        return self.images.shape[0]

    @property
    def num_frames(self) -> int:
        return self.images.shape[1]

    @property
    def num_views(self) -> int:
        return self.images.shape[2]

    @property
    def has_labels(self) -> bool:
        return self.joints_headset is not None

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> "EgoBatch":
        """Move tensors to ``device``; floating tensors (not masks or indices) also to ``dtype`` if given."""

        def move(x: Any) -> Any:
            if isinstance(x, Tensor):
                if dtype is not None and x.is_floating_point():
                    return x.to(device=device, dtype=dtype)
                return x.to(device=device)
            if isinstance(x, RigBatch):
                return x.to(device=device, dtype=dtype)
            return x

        return dataclasses.replace(self, **{f.name: move(getattr(self, f.name)) for f in fields(self)})

    def clip(self, i: int) -> "EgoBatch":
        """Sample ``i`` as a single-sample batch (``B = 1``; views of tensors, not copies)."""
        if not 0 <= i < self.batch_size:
            raise IndexError(f"clip {i} of a batch of {self.batch_size}")

        def pick(x: Any) -> Any:
            if isinstance(x, Tensor):
                return x[i:i + 1]
            if isinstance(x, RigBatch):
                return dataclasses.replace(x, **{f.name: pick(getattr(x, f.name)) for f in fields(x)})
            return x

        out = {f.name: pick(getattr(self, f.name)) for f in fields(self)}
        out["sequence_ids"] = self.sequence_ids[i:i + 1]
        return EgoBatch(**out)

    def clip_keys(self) -> list[str]:
        """``"<sequence id>@<first frame index>"`` per clip (``"<sequence id>@None"`` without frame indices): the
        identity of a clip in batch logs and pseudo-label shards."""
        firsts = self.frame_indices[:, 0].tolist() if self.frame_indices is not None else [None] * self.batch_size
        return [f"{seq}@{first}" for seq, first in zip(self.sequence_ids, firsts)]

    def pin_memory(self) -> "EgoBatch":
        """Every tensor (the rig's too) in page-locked memory: what a DataLoader with ``pin_memory=True`` calls, so
        the host-to-GPU copy can overlap compute."""

        def pin(x: Any) -> Any:
            if isinstance(x, Tensor):
                return x.pin_memory()
            if isinstance(x, RigBatch):
                return dataclasses.replace(x, **{f.name: pin(getattr(x, f.name)) for f in fields(x)})
            return x

        return dataclasses.replace(self, **{f.name: pin(getattr(self, f.name)) for f in fields(self)})

    def without_labels(self) -> "EgoBatch":
        """The same inputs with every label removed (for unlabeled / pseudo-labeled training)."""
        return dataclasses.replace(self, **{name: None for name in LABEL_FIELDS})


def collate_batches(items: list[EgoBatch]) -> EgoBatch:
    """Concatenate single-sample (or smaller) batches along the batch axis.

    Every item must carry the same set of optional fields; a mismatch raises ``ValueError`` naming the field
    (mixing labeled and unlabeled samples in one batch is a bug upstream, not something to paper over).
    """
    if not items:
        raise ValueError("cannot collate an empty list of batches")
    out: dict[str, Any] = {}
    for f in fields(EgoBatch):
        values = [getattr(it, f.name) for it in items]
        if f.name == "rig":
            out[f.name] = RigBatch.cat(values)
        elif f.name == "sequence_ids":
            out[f.name] = [s for v in values for s in v]
        elif all(v is None for v in values):
            out[f.name] = None
        elif any(v is None for v in values):
            raise ValueError(f"cannot collate: field {f.name!r} is present in some samples and missing in others")
        else:
            try:
                out[f.name] = torch.cat(values, dim=0)
            except RuntimeError as exc:
                shapes = sorted({tuple(v.shape) for v in values})
                raise ValueError(f"cannot collate field {f.name!r}: shapes differ {shapes}") from exc
    return EgoBatch(**out)
