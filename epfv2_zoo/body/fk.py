"""Forward kinematics of a :class:`~epfv2_zoo.body.skeleton.Skeleton` with per-sample bone scales.

Conventions: ``local_rotations[..., j]`` rotates joint ``j``'s frame relative to its parent's frame
(identity everywhere = the rest pose); the global rotation is ``G_j = G_parent @ L_j`` and the
position ``p_j = p_parent + G_parent @ (s_j * o_j)`` with ``o_j`` the rest offset (metres) and
``s_j`` the bone scale. The root: ``G_root = R @ L_root`` and ``p_root = R @ (s_root * o_root) + t``
with ``root_transform = [R | t]`` (``frame_from_root``, e.g. ``headset_from_root``; identity if
omitted, so outputs are then in the body frame). Rotation matrices act on column vectors.

Why our own FK: pytorch-kinematics builds its chains from URDF/MJCF with fixed link geometry and
1-DoF joints; it cannot take a bone scale per sample, which the body model (and the EPFv2
parameter head) needs. This FK is tested against a pytorch-kinematics chain
(:mod:`epfv2_zoo.body.pk_chain`) built with the same offsets and scales. It works level by
level of the tree, like pytorch-kinematics' own kernel, on 4x4 homogeneous transforms: joint ``j``'s local
transform is ``[L_j | s_j o_j]``, so ``T_j = T_parent @ M_j`` gives both ``G_j`` and ``p_j`` in one batched gather +
matmul per depth (8 for the 26-joint body) and no per-joint Python. The level plan (orders, parent indices, the
rest offsets as tensors) is built once per skeleton and device: building the offsets tensor from the skeleton's
tuples alone took longer than the whole FK of one frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from epfv2_zoo.body.skeleton import Skeleton
from epfv2_zoo.geometry.shapes import broadcast_shape

Tensor = torch.Tensor


@dataclass
class FKOutput:
    """Result of :func:`forward_kinematics`.

    Attributes:
        positions: ``(..., J, 3)`` joint positions in metres, in the frame of ``root_transform``.
        global_rotations: ``(..., J, 3, 3)`` joint-frame orientations in that frame.
    """

    positions: Tensor
    global_rotations: Tensor
    #: ``(..., J, 4, 4)`` ``frame_from_joint`` transforms (rotation ``global_rotations``, translation ``positions``).
    transforms: Tensor | None = None


@dataclass
class _LevelPlan:
    """Level ordering of a skeleton on one device: joints in level order, level sizes, per level > 0 the index of
    each joint's parent within the previous level, the inverse permutation back to joint order; and per dtype the
    rest offsets ``(J, 3)`` and the homogeneous bottom row ``(1, 4)``."""

    order: Tensor
    sizes: tuple[int, ...]
    parent_pos: tuple[Tensor, ...]
    inverse: Tensor
    skeleton: Skeleton
    device: torch.device
    constants: dict = field(default_factory=dict)

    def offsets_and_bottom(self, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
        hit = self.constants.get(dtype)
        if hit is None:
            with torch.inference_mode(False):
                bottom = torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=dtype, device=self.device)
                hit = self.constants[dtype] = (self.skeleton.offsets_tensor(dtype, self.device), bottom)
        return hit

    def scale_index(self) -> Tensor:
        """``(J,)``: joint j's entry of ``[scale_vector, 1]`` (:func:`expand_scale_vector`)."""
        hit = self.constants.get("scale_index")
        if hit is None:
            s = self.skeleton.num_scale_groups
            with torch.inference_mode(False):
                hit = self.constants["scale_index"] = torch.tensor(
                    [g if g >= 0 else s for g in self.skeleton.scale_groups], device=self.device)
        return hit


#: ``(id(skeleton), device) -> plan``; the plan holds the skeleton, so an id is never reused while cached.
_PLANS: dict[tuple[int, torch.device], _LevelPlan] = {}


def _level_plan(skeleton: Skeleton, device: torch.device) -> _LevelPlan:
    """The cached :class:`_LevelPlan` (keyed by identity: hashing a skeleton's tuples costs more than a lookup)."""
    plan = _PLANS.get((id(skeleton), device))
    if plan is not None and plan.skeleton is skeleton:
        return plan
    levels = skeleton.levels()
    # Cached across calls: built outside inference mode, so a plan first made during `predict` stays usable by
    # autograd in a later training step of the same process.
    with torch.inference_mode(False):
        order = torch.tensor(skeleton.topological_order(), device=device)
        parent_pos = []
        for d in range(1, len(levels)):
            prev = {j: k for k, j in enumerate(levels[d - 1])}
            parent_pos.append(torch.tensor([prev[skeleton.parents[j]] for j in levels[d]], device=device))
        inverse = torch.empty_like(order)
        inverse[order] = torch.arange(len(order), device=device)
    if len(_PLANS) >= 64:
        _PLANS.clear()
    plan = _PLANS[(id(skeleton), device)] = _LevelPlan(order, tuple(len(level) for level in levels), tuple(parent_pos),
                                                       inverse, skeleton, device)
    return plan


def forward_kinematics(
    skeleton: Skeleton,
    local_rotations: Tensor,
    bone_scales: Tensor | None = None,
    root_transform: Tensor | None = None,
) -> FKOutput:
    """Joint positions and orientations from local joint rotations and bone scales.

    Args:
        skeleton: the kinematic tree with rest offsets (metres).
        local_rotations: ``(..., J, 3, 3)`` rotation of each joint relative to its parent.
        bone_scales: ``(..., J)`` multiplicative scale of each joint's rest offset (1 = rest length;
            the root's entry scales the root's rest position); ``None`` = all ones. See
            :func:`expand_scale_vector` to build it from a body scale vector.
        root_transform: ``(..., 4, 4)`` ``frame_from_root``; ``None`` = identity (body frame).

    All leading shapes broadcast against each other. Differentiable in all tensor inputs.

    Returns:
        :class:`FKOutput` with positions ``(..., J, 3)`` (metres) and global rotations
        ``(..., J, 3, 3)``, in the frame of ``root_transform``.
    """
    j = skeleton.num_joints
    if local_rotations.shape[-3:] != (j, 3, 3):
        raise ValueError(f"local_rotations must end in ({j}, 3, 3) for skeleton {skeleton.name!r}, "
                         f"got {tuple(local_rotations.shape)}")
    dtype, device = local_rotations.dtype, local_rotations.device
    batch = local_rotations.shape[:-3]
    plan = _level_plan(skeleton, device)
    offsets, bottom = plan.offsets_and_bottom(dtype)
    if bone_scales is not None:
        if bone_scales.shape[-1:] != (j,):
            raise ValueError(f"bone_scales must end in {j}, got {tuple(bone_scales.shape)}")
        batch = broadcast_shape(batch, bone_scales.shape[:-1])
        offsets = offsets * bone_scales.unsqueeze(-1)
    if root_transform is not None:
        if root_transform.shape[-2:] != (4, 4):
            raise ValueError(f"root_transform must end in (4, 4), got {tuple(root_transform.shape)}")
        batch = broadcast_shape(batch, root_transform.shape[:-2])
    # Local homogeneous transforms [L_j | s_j o_j; 0 0 0 1] in level order, split into contiguous per-level blocks:
    # the backward of split is one cat, and each level only gathers parents from the (small) previous block.
    rots = local_rotations.expand(*batch, j, 3, 3).index_select(-3, plan.order)
    offs = offsets.expand(*batch, j, 3).index_select(-2, plan.order).unsqueeze(-1)
    local = torch.cat((torch.cat((rots, offs), dim=-1), bottom.expand(*batch, j, 1, 4)), dim=-2)  # (..., J, 4, 4)
    local_levels = torch.split(local, plan.sizes, dim=-3)
    root = local_levels[0]
    if root_transform is not None:
        root = root_transform[..., None, :, :] @ root
    levels = [root.expand(*batch, 1, 4, 4)]
    for local_l, pidx in zip(local_levels[1:], plan.parent_pos):
        levels.append(levels[-1].index_select(-3, pidx) @ local_l)
    transforms = torch.cat(levels, dim=-3).index_select(-3, plan.inverse)
    return FKOutput(positions=transforms[..., :3, 3], global_rotations=transforms[..., :3, :3], transforms=transforms)


def expand_scale_vector(skeleton: Skeleton, scale_vector: Tensor) -> Tensor:
    """Per-joint bone scales ``(..., J)`` from a body scale vector ``S`` ``(..., num_scale_groups)``.

    Joint ``j`` takes ``S[..., skeleton.scale_groups[j]]``; joints in group ``-1`` (root,
    zero-length bones) get 1.
    """
    s = skeleton.num_scale_groups
    if scale_vector.shape[-1:] != (s,):
        raise ValueError(f"scale_vector must end in {s} (the scale groups of {skeleton.name!r}), "
                         f"got {tuple(scale_vector.shape)}")
    padded = torch.cat([scale_vector, torch.ones_like(scale_vector[..., :1])], dim=-1)
    return padded.index_select(-1, _level_plan(skeleton, scale_vector.device).scale_index())


def bone_lengths_of(skeleton: Skeleton, positions: Tensor) -> Tensor:
    """Length of each joint's bone ``(..., J)`` (metres, 0 for the root) from positions ``(..., J, 3)``."""
    if positions.shape[-2:] != (skeleton.num_joints, 3):
        raise ValueError(f"positions must end in ({skeleton.num_joints}, 3), got {tuple(positions.shape)}")
    parents = torch.tensor([p if p >= 0 else j for j, p in enumerate(skeleton.parents)],
                           device=positions.device)
    return (positions - positions[..., parents, :]).norm(dim=-1)
