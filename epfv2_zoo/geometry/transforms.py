"""Rigid transforms as 4x4 homogeneous matrices.

Conventions (stated once, used everywhere in epfv2_zoo):

* A transform is named ``a_from_b``: it maps points expressed in frame ``b`` to frame ``a``,
  ``p_a = a_from_b @ p_b``. Composition reads right to left: ``a_from_c = a_from_b @ b_from_c``.
* Transforms are ``(..., 4, 4)`` float tensors with last row ``[0, 0, 0, 1]``; any leading batch shape.
* Units are metres.
* The world frame's up axis is +y (EgoBody3M convention). The headset frame is right-handed with
  x = left, y = up, z = forward. Cameras use OpenCV axes (x right, y down, z forward).
"""

from __future__ import annotations

import math

import torch

from epfv2_zoo.errors import rigidity_message
from epfv2_zoo.geometry.shapes import broadcast_shape

Tensor = torch.Tensor

#: The world's up axis (EgoBody3M: y-up).
WORLD_UP = (0.0, 1.0, 0.0)


def make_transform(rotation: Tensor, translation: Tensor) -> Tensor:
    """Build ``(..., 4, 4)`` transforms from rotations ``(..., 3, 3)`` and translations ``(..., 3)``."""
    if rotation.shape[-2:] != (3, 3):
        raise ValueError(f"rotation must end in (3, 3), got {tuple(rotation.shape)}")
    if translation.shape[-1] != 3:
        raise ValueError(f"translation must end in 3, got {tuple(translation.shape)}")
    batch = broadcast_shape(rotation.shape[:-2], translation.shape[:-1])
    out = torch.zeros(*batch, 4, 4, dtype=rotation.dtype, device=rotation.device)
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def rotation_of(transform: Tensor) -> Tensor:
    """The ``(..., 3, 3)`` rotation block of ``(..., 4, 4)`` transforms."""
    return transform[..., :3, :3]


def translation_of(transform: Tensor) -> Tensor:
    """The ``(..., 3)`` translation of ``(..., 4, 4)`` transforms."""
    return transform[..., :3, 3]


def invert_transform(a_from_b: Tensor) -> Tensor:
    """Invert rigid ``(..., 4, 4)`` transforms: returns ``b_from_a`` (uses R^T, exact for rigid inputs)."""
    rot_t = rotation_of(a_from_b).transpose(-1, -2)
    trans = -(rot_t @ translation_of(a_from_b).unsqueeze(-1)).squeeze(-1)
    return make_transform(rot_t, trans)


def compose(*transforms: Tensor) -> Tensor:
    """Compose transforms left to right as matrix products: ``compose(a_from_b, b_from_c) = a_from_c``."""
    if not transforms:
        raise ValueError("compose needs at least one transform")
    out = transforms[0]
    for t in transforms[1:]:
        out = out @ t
    return out


def apply_transform(a_from_b: Tensor, points_b: Tensor) -> Tensor:
    """Map points ``(..., N, 3)`` in frame b to frame a with ``a_from_b`` ``(..., 4, 4)``.

    The leading shapes broadcast: a transform ``(B, 4, 4)`` applies to points ``(B, N, 3)``.
    """
    if points_b.shape[-1] != 3:
        raise ValueError(f"points must end in 3, got {tuple(points_b.shape)}")
    rot = rotation_of(a_from_b)
    trans = translation_of(a_from_b)
    return points_b @ rot.transpose(-1, -2) + trans.unsqueeze(-2)


def rigidity_error(transform: Tensor) -> Tensor:
    """Per-transform deviation from a rigid motion, ``(...)``.

    The max of ``|R^T R - I|``, ``|det R - 1|`` and ``|last row - [0, 0, 0, 1]|``.
    """
    rot = rotation_of(transform)
    eye = torch.eye(3, dtype=transform.dtype, device=transform.device)
    ortho = (rot.transpose(-1, -2) @ rot - eye).abs().amax(dim=(-1, -2))
    # det R as the triple product r0 . (r1 x r2): the 3x3 formula, without LAPACK's LU (most of the cost of checking
    # one headset pose per streamed frame).
    det = ((rot[..., 0, :] * torch.linalg.cross(rot[..., 1, :], rot[..., 2, :])).sum(-1) - 1.0).abs()
    bottom = transform[..., 3, :] - torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=transform.dtype,
                                                 device=transform.device)
    return torch.maximum(torch.maximum(ortho, det), bottom.abs().amax(dim=-1))


def max_rigidity_error(transform: Tensor) -> Tensor:
    """0-d float64: the largest :func:`rigidity_error` of the ``(..., 4, 4)`` transforms, NaN when any entry (the
    translation included, which the rigidity error does not read) is not finite, 0 for no transforms. No host sync,
    so a compiled graph can compute it."""
    t = transform.detach().double()
    if t.numel() == 0:
        return torch.zeros((), dtype=torch.float64, device=t.device)
    return torch.where(torch.isfinite(t).all(), rigidity_error(t).amax(), math.nan)


def check_rigid(transform: Tensor, name: str = "transform", atol: float = 1e-4) -> None:
    """Raise ``ValueError`` naming ``name`` unless every ``(..., 4, 4)`` transform is finite and rigid."""
    if transform.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must end in (4, 4), got {tuple(transform.shape)}")
    message = rigidity_message(name, max_rigidity_error(transform).item(), atol)
    if message:
        raise ValueError(message)


def yaw_frame(world_from_headset: Tensor, up: tuple[float, float, float] = WORLD_UP) -> Tensor:
    """Gravity-aligned, yaw-only frame of headset poses: ``world_from_yaw`` ``(..., 4, 4)``.

    The returned frame has its origin on the floor (world up-coordinate 0) directly below the headset,
    its y axis along world up, and its z axis along the headset's forward direction projected onto the
    floor plane. Expressing quantities in it removes the user's position on the floor and heading, and
    keeps pitch, roll and height. Only y-up worlds are supported (EgoBody3M); a looking straight up or
    down headset falls back to its up axis projected on the floor to define the heading.
    """
    if tuple(up) != WORLD_UP:
        raise NotImplementedError("yaw_frame supports y-up worlds only")
    rot = rotation_of(world_from_headset)
    forward = rot[..., :, 2]
    # When the forward axis is near vertical, use the headset's -up/+up axis to define heading.
    alt = -rot[..., :, 1] * torch.sign(forward[..., 1:2])
    horiz = forward[..., [0, 2]]
    alt_h = alt[..., [0, 2]]
    use_alt = horiz.norm(dim=-1, keepdim=True) < 1e-6
    horiz = torch.where(use_alt, alt_h, horiz)
    horiz = horiz / horiz.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    fx, fz = horiz[..., 0], horiz[..., 1]
    zero = torch.zeros_like(fx)
    one = torch.ones_like(fx)
    # Columns: x = up x z (right-handed with y up, z forward), y = up, z = forward on the floor.
    x_axis = torch.stack([fz, zero, -fx], dim=-1)
    y_axis = torch.stack([zero, one, zero], dim=-1)
    z_axis = torch.stack([fx, zero, fz], dim=-1)
    r = torch.stack([x_axis, y_axis, z_axis], dim=-1)
    pos = translation_of(world_from_headset)
    origin = torch.stack([pos[..., 0], zero, pos[..., 2]], dim=-1)
    return make_transform(r, origin)


def yaw_rotation(angle: float | Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
    """Rotation ``(..., 3, 3)`` about the world up (+y) axis by ``angle`` radians."""
    a = torch.as_tensor(angle, dtype=dtype)
    c, s = torch.cos(a), torch.sin(a)
    z, o = torch.zeros_like(a), torch.ones_like(a)
    return torch.stack([
        torch.stack([c, z, s], -1),
        torch.stack([z, o, z], -1),
        torch.stack([-s, z, c], -1),
    ], -2)


def cm_to_m(x: Tensor) -> Tensor:
    """Centimetres to metres (also the translation of a 4x4 transform if given one)."""
    if x.shape[-2:] == (4, 4):
        out = x.clone()
        out[..., :3, 3] = x[..., :3, 3] / 100.0
        return out
    return x / 100.0


DEG = math.pi / 180.0
