"""What the Table 1 baselines share with EPFv2's interface, so the zoo's training system, metrics, export and
tracker take them unchanged.

A baseline is a plain ``nn.Module`` with the attributes the rest of the zoo reads from an ``EPFv2``: ``cfg`` (an
:class:`~epfv2_zoo.models.config.EPFv2Config` with ``architecture`` set), ``skeleton``, ``backbone``, ``query`` (with
``needs_headset_pose``), ``uncertainty_head`` (None: neither baseline has one), ``uncertainty_detach`` (set by training,
unused), ``default_rig``, ``provenance`` and ``parts``; its ``forward`` takes the same arguments (or an ``EgoBatch``) and
returns an :class:`~epfv2_zoo.models.epfv2.EPFv2Output`. Input validation and ``stream()`` are EPFv2's own methods,
reused as they are (they read only ``cfg``, ``query`` and ``default_rig``).
"""

from __future__ import annotations

import torch
from torch import nn

from epfv2_zoo.body import Skeleton
from epfv2_zoo.geometry.rig import RigBatch
from epfv2_zoo.geometry.transforms import apply_transform
import epfv2_zoo.models.epfv2 as epfv2_module
from epfv2_zoo.models.config import EPFv2Config
from epfv2_zoo.models.epfv2 import EPFv2, EPFv2Output

Tensor = torch.Tensor


class BaselineModel(nn.Module):
    """Base of the baseline networks: the shared attributes, the image encoder and the output assembly."""

    def __init__(self, cfg: EPFv2Config, *, skeleton: Skeleton, backbone: nn.Module, projection: nn.Module) -> None:
        super().__init__()
        self.cfg = cfg
        self.skeleton = skeleton
        self.backbone = backbone
        self.projection = projection
        self.uncertainty_head = None
        #: Set by the training system for EPFv2's uncertainty head; the baselines have none, so it does nothing.
        self.uncertainty_detach: float = 0.0
        self.default_rig = None
        self.provenance = None

    # Same checks and tracker as EPFv2 (they use cfg, query.needs_headset_pose and default_rig only).
    validate_inputs = EPFv2.validate_inputs
    stream = EPFv2.stream

    @property
    def num_joints(self) -> int:
        return self.skeleton.num_joints

    def encode_maps(self, images: Tensor) -> Tensor:
        """Images ``(B, T, V, Cin, H, W)`` in [0, 1] -> projected feature maps ``(B, T, V, C, h, w)``."""
        b, t, v = images.shape[:3]
        maps = self.projection(self.backbone(images.flatten(0, 2)))
        return maps.reshape(b, t, v, *maps.shape[1:])  # reshape, not unflatten: traces with a dynamic batch

    @staticmethod
    def next_pose(world_from_headset: Tensor | None, previous_pose: Tensor, has_previous: Tensor):
        """The streaming state's ``(previous_pose, has_previous)`` after a frame with ``world_from_headset (B, 4, 4)``
        (or None: the old ones stay)."""
        if world_from_headset is None:
            return previous_pose, has_previous
        return world_from_headset, torch.ones_like(has_previous)

    @staticmethod
    def unpack(images, rig, world_from_headset, subject, frame_valid):
        """``forward``'s arguments, taken from an ``EgoBatch``-like object when one is passed as ``images``."""
        if hasattr(images, "images") and rig is None:
            batch = images
            return batch.images, batch.rig, batch.world_from_headset, batch.subject, batch.frame_valid
        return images, rig, world_from_headset, subject, frame_valid

    @staticmethod
    def project(rig: RigBatch, points: Tensor, projector=None) -> tuple[Tensor, Tensor]:
        """``points (B, T, J, 3)`` (headset frame) -> pixels ``(B, T, V, J, 2)`` and valid ``(B, T, V, J)``, through a
        tracker's prebuilt ``projector`` (``ViewProjector`` of ``rig``) when given."""
        if projector is not None:
            return projector.project(points)
        # Looked up in EPFv2's module at call time, as EPFv2 does: the export wrappers swap that name to trace rigs
        # that mix camera models (export/wrappers.py, _static_projection).
        return epfv2_module.project_to_views(rig, points)

    def assemble(self, proposal: Tensor, joints: Tensor, rig: RigBatch, world_from_headset: Tensor | None,
                 pixels: Tensor | None = None, valid: Tensor | None = None, projector=None) -> EPFv2Output:
        """The typed output: proposal and refined joints ``(B, T, J, 3)`` (headset frame, m), world joints through
        ``world_from_headset``, and the proposal projected into every view (computed here unless given)."""
        if pixels is None:
            pixels, valid = self.project(rig, proposal.detach(), projector)
        world = None
        if world_from_headset is not None:
            world = apply_transform(world_from_headset.to(joints.dtype), joints)
        return EPFv2Output(proposal=proposal, joints_headset=joints, joints_world=world, proposal_2d=pixels,
                           proposal_2d_valid=valid)
