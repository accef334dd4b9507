"""The headset rigidly worn on the head, and a head frame derived from joint positions.

Frames: head frame = the global frame of joint 0 (b_head, base of the skull): x = left, y = up,
z = forward at rest. Headset frame: x = left, y = up, z = forward (EgoBody3M). How a device sits on the head is
its :class:`HeadsetMount`: the default (:data:`EGOBODY3M_MOUNT`) puts the headset origin
:data:`HEADSET_OFFSET_IN_HEAD` from the base of the skull (EgoBody3M's sample: b_head is ~8 cm below and
~6.5 cm behind the headset origin), with the headset axes parallel to the head frame's. Another device sits
elsewhere and may be tilted; ``world_from_headset = world_from_head @ head_from_headset(mount)``. Metres, 4x4
transforms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from epfv2_zoo.body import EGOBODY3M_SKELETON
from epfv2_zoo.geometry.transforms import make_transform

Tensor = torch.Tensor

#: Headset origin in the head frame (m): 8 cm up, 6.5 cm forward of the base of the skull.
HEADSET_OFFSET_IN_HEAD = (0.0, 0.08, 0.065)

_HEAD, _NECK, _L_SHOULDER, _R_SHOULDER = 0, 9, 1, 5


@dataclass(frozen=True)
class HeadsetMount:
    """How a device sits on the head: where its origin is and how it is tilted.

    Attributes:
        offset_in_head: headset origin in the head frame (x left, y up, z forward), metres.
        pitch_deg: tilt about the head's x axis, degrees; positive = the headset's forward axis points down
            (the headset's z is ``(0, -sin p, cos p)`` and its y ``(0, cos p, sin p)`` in the head frame).
    """

    offset_in_head: tuple[float, float, float] = HEADSET_OFFSET_IN_HEAD
    pitch_deg: float = 0.0

    def __post_init__(self) -> None:
        if len(self.offset_in_head) != 3 or not all(math.isfinite(v) for v in self.offset_in_head):
            raise ValueError(f"offset_in_head must be 3 finite metres, got {self.offset_in_head!r}")
        if not (math.isfinite(self.pitch_deg) and abs(self.pitch_deg) < 90.0):
            raise ValueError(f"pitch_deg must be in (-90, 90), got {self.pitch_deg!r}")


#: The EgoBody3M-like headset (the default rig): origin 8 cm above and 6.5 cm in front of b_head, level.
EGOBODY3M_MOUNT = HeadsetMount()


def head_from_headset(dtype: torch.dtype = torch.float32, mount: HeadsetMount = EGOBODY3M_MOUNT) -> Tensor:
    """The fixed ``(4, 4)`` headset pose in the head frame of a device worn as ``mount``."""
    c, s = math.cos(math.radians(mount.pitch_deg)), math.sin(math.radians(mount.pitch_deg))
    rotation = torch.tensor([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]], dtype=dtype)
    return make_transform(rotation, torch.tensor(mount.offset_in_head, dtype=dtype))


def headset_pose(world_from_head: Tensor, mount: HeadsetMount = EGOBODY3M_MOUNT) -> Tensor:
    """``world_from_headset (..., 4, 4)`` from ``world_from_head (..., 4, 4)`` for a device worn as ``mount``."""
    if world_from_head.shape[-2:] != (4, 4):
        raise ValueError(f"world_from_head must end in (4, 4), got {tuple(world_from_head.shape)}")
    return world_from_head @ head_from_headset(world_from_head.dtype, mount).to(world_from_head.device)


def _frame(up: Tensor, left: Tensor) -> Tensor:
    """Rotation ``(..., 3, 3)`` with columns (x = left, y = up, z = forward) from an up vector and an
    approximate left vector (Gram-Schmidt; ``left`` is made orthogonal to ``up``)."""
    y = up / up.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    x = left - (left * y).sum(-1, keepdim=True) * y
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    z = torch.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def _joint_frame(joints: Tensor) -> Tensor:
    up = joints[..., _HEAD, :] - joints[..., _NECK, :]
    left = joints[..., _L_SHOULDER, :] - joints[..., _R_SHOULDER, :]
    return _frame(up, left)


def head_pose_from_joints(joints_world: Tensor) -> Tensor:
    """Estimate ``world_from_head (..., 4, 4)`` from joint positions ``(..., 26, 3)`` (world, m).

    The frame is built from the neck -> b_head direction (up) and the right -> left scapula line (left),
    then corrected by the same construction on the template rest pose, so the rest pose gives the
    identity rotation (the neck leans forward at rest). Head roll and nodding relative to the neck are
    not observable from joints alone; poses from :func:`~epfv2_zoo.data.synthetic.motion.generate_motion`
    carry the exact ``world_from_head`` instead.
    """
    if joints_world.shape[-2:] != (EGOBODY3M_SKELETON.num_joints, 3):
        raise ValueError(f"joints_world must end in (26, 3), got {tuple(joints_world.shape)}")
    rest = EGOBODY3M_SKELETON.rest_positions(joints_world.dtype).to(joints_world.device)
    rotation = _joint_frame(joints_world) @ _joint_frame(rest).transpose(-1, -2)
    return make_transform(rotation, joints_world[..., _HEAD, :])
