"""Render a joint trajectory through a headset rig into a labelled :class:`~epfv2_zoo.data.batch.EgoBatch`.

Frames and units: world y-up, metres; ``world_from_headset = world_from_head @ head_from_headset(mount)``
(:mod:`epfv2_zoo.data.synthetic.headset`); labels in the headset frame (x left, y up, z forward); 2D labels
are the rig projection of the 3D labels (pixel centres at integers) and ``visibility`` is the camera
model's validity *and* inside the image (it does not model occlusion). Batch size 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from epfv2_zoo.body import EGOBODY3M_SKELETON, bone_lengths_of
from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.synthetic.headset import EGOBODY3M_MOUNT, HeadsetMount, head_pose_from_joints, headset_pose
from epfv2_zoo.data.synthetic.render import BodyGeometry, RenderOutput, render_frames
from epfv2_zoo.data.synthetic.scene import Scene, get_style, sample_scene
from epfv2_zoo.data.synthetic.subject import Subject, primitive_segments, sample_subject, template_height
from epfv2_zoo.geometry.rig import Rig, project_to_views
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform

Tensor = torch.Tensor


@dataclass
class RenderedSequence:
    """A rendered clip: the labelled ``batch`` (B = 1) and the renderer's depth / hit maps ``render``."""

    batch: EgoBatch
    render: RenderOutput


def measured_bone_scales(joints: Tensor) -> Tensor:
    """Per-joint bone scales ``(26,)``: median over frames of bone length / template rest length
    (1 for the root and zero-length bones). ``joints``: ``(T, 26, 3)`` metres."""
    rest = torch.tensor(EGOBODY3M_SKELETON.bone_lengths(), dtype=joints.dtype, device=joints.device)
    lengths = bone_lengths_of(EGOBODY3M_SKELETON, joints).median(dim=0).values
    return torch.where(rest > 1e-6, lengths / rest.clamp_min(1e-6), torch.ones_like(rest))


def _check_joints(joints_world: Tensor) -> None:
    if joints_world.dim() != 3 or joints_world.shape[1:] != (EGOBODY3M_SKELETON.num_joints, 3):
        raise ValueError(f"joints_world must be (T, 26, 3) metres, got {tuple(joints_world.shape)}")
    if not torch.isfinite(joints_world).all():
        raise ValueError("joints_world contains non-finite values")


def body_geometry(joints_world: Tensor, subject: Subject, channels: int) -> BodyGeometry:
    """Capsules ``(T, K, 3)`` (world frame) from joints ``(T, 26, 3)`` and the subject's radii / albedo."""
    starts, ends = primitive_segments(joints_world.float(), subject.extends)
    return BodyGeometry(starts=starts, ends=ends, radii=subject.radii, albedo=subject.albedo_channels(channels))


def _subject_for(joints_world: Tensor, subject: Subject | None, seed: int) -> tuple[Subject, float]:
    """The subject to draw and its height (m). Without one, a sampled appearance resized to the joints."""
    if subject is not None:
        return subject, subject.height
    sampled = sample_subject(seed)
    size = float(measured_bone_scales(joints_world.float()).median())
    ratio = size / float(sampled.scale_vector.mean())
    resized = Subject(height=size * template_height(), scale_vector=sampled.scale_vector * ratio,
                      bone_scales=sampled.bone_scales * ratio, radii=sampled.radii * ratio,
                      albedo=sampled.albedo, extends=sampled.extends * ratio, seed=sampled.seed)
    return resized, resized.height


def render_sequence(joints_world: Tensor, rig: Rig, seed: int = 0,
                    world_from_head: Tensor | None = None, subject: Subject | None = None,
                    scene: Scene | None = None, domain: str = "default", sequence_id: str = "synthetic",
                    frame_indices: Tensor | None = None, mount: HeadsetMount = EGOBODY3M_MOUNT) -> RenderedSequence:
    """Like :func:`render_motion`, also returning the depth and hit maps of the renderer."""
    _check_joints(joints_world)
    t = joints_world.shape[0]
    joints_world = joints_world.float()
    if world_from_head is None:
        world_from_head = head_pose_from_joints(joints_world)
    if world_from_head.shape != (t, 4, 4):
        raise ValueError(f"world_from_head must be ({t}, 4, 4), got {tuple(world_from_head.shape)}")
    frame_indices = torch.arange(t) if frame_indices is None else frame_indices.long()
    if frame_indices.shape != (t,):
        raise ValueError(f"frame_indices must be ({t},), got {tuple(frame_indices.shape)}")
    subject, height = _subject_for(joints_world, subject, seed)
    scene = scene if scene is not None else sample_scene(seed, get_style(domain))
    world_from_headset = headset_pose(world_from_head.float(), mount)
    render = render_frames(rig, world_from_headset, body_geometry(joints_world, subject, rig.channels),
                           joints_world, scene, frame_indices, channels=rig.channels)
    rig_batch = rig.to_batch(1)
    joints_headset = apply_transform(invert_transform(world_from_headset), joints_world)
    joints_2d, visibility = project_to_views(rig_batch, joints_headset[None])
    j = EGOBODY3M_SKELETON.num_joints
    batch = EgoBatch(
        images=render.images[None], rig=rig_batch, world_from_headset=world_from_headset[None],
        joints_world=joints_world[None], joints_headset=joints_headset[None], joints_2d=joints_2d,
        visibility=visibility, joint_valid=torch.ones(1, t, j, dtype=torch.bool),
        frame_valid=torch.ones(1, t, dtype=torch.bool), body_scales=measured_bone_scales(joints_world)[None],
        subject=torch.tensor([[height]], dtype=torch.float32), sequence_ids=[sequence_id],
        frame_indices=frame_indices[None],
    )
    return RenderedSequence(batch=batch, render=render)


def render_motion(joints_world: Tensor, rig: Rig, seed: int = 0,
                  world_from_head: Tensor | None = None, subject: Subject | None = None,
                  scene: Scene | None = None, domain: str = "default", sequence_id: str = "synthetic",
                  frame_indices: Tensor | None = None, mount: HeadsetMount = EGOBODY3M_MOUNT) -> EgoBatch:
    """Render joints through a headset rig into a labelled batch of one clip.

    Args:
        joints_world: ``(T, 26, 3)`` EgoBody3M joints in the world (y-up, m, floor at y = 0).
        rig: the cameras at the model's input size (e.g. :func:`~epfv2_zoo.data.synthetic.rigs.default_rig`
            ``(create_model(name).cfg.image_size)``); ``rig.channels`` sets C (1 monochrome, 3 RGB).
        seed: seeds the scene (textures, light, noise) and, without ``subject``, the body appearance.
        world_from_head: ``(T, 4, 4)`` head poses; ``None`` = derived from the joints
            (:func:`~epfv2_zoo.data.synthetic.headset.head_pose_from_joints`).
        subject: body radii and albedo (and height); ``None`` = sampled from ``seed``, resized to the joints.
        scene: appearance; ``None`` = sampled from ``seed`` and the ``domain`` style.
        domain: ``"default"`` or ``"shifted"`` (ignored when ``scene`` is given).
        sequence_id: the batch's sequence id.
        frame_indices: ``(T,)`` frame numbers (default ``0..T-1``); noise and exposure depend on them.
        mount: how the headset sits on the head (default: the EgoBody3M-like headset; ``get_mount("headset-b")``
            for headset B).

    Returns:
        :class:`EgoBatch` with B = 1: images ``(1, T, V, C, H, W)`` in [0, 1], rig, world_from_headset
        ``(1, T, 4, 4)``, joints_world / joints_headset ``(1, T, 26, 3)``, joints_2d ``(1, T, V, 26, 2)``,
        visibility ``(1, T, V, 26)``, joint_valid, frame_valid, body_scales ``(1, 26)`` (measured bone
        length ratios), subject ``(1, 1)`` (height, m), sequence_ids, frame_indices.
    """
    return render_sequence(joints_world, rig, seed, world_from_head, subject, scene, domain, sequence_id,
                           frame_indices, mount).batch
