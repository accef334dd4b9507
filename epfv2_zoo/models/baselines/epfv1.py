"""EgoPoseFormer v1 (Yang et al., ECCV 2024) from the zoo's parts: the Table 1 baseline, as the EPFv2 paper recaps it
(Sec. 3.1) and its supplementary draws the deformable stereo attention.

For a clip of T frames from V cameras (each frame independent: EPFv1 has no temporal model):

1. the zoo's backbone and 1x1 projection give per-view maps ``(B, T, V, C, h, w)``;
2. pose proposal (Eq. 1): ``MLP(Concat_v AvgPool(F_v))`` -> ``(B, T, J, 3)`` (headset frame, m);
3. joint query tokens (Eq. 2): ``MLP_JQT(eta_j, x_j, y_j, z_j)`` with ``eta_j = j / J`` (j = 1..J);
4. the proposal is projected into every view with the batch's rig (the anchors ``o_j^v``); the PRFormer's layers
   (:class:`~epfv2_zoo.layers.prformer_layer.PRFormerLayer`: deformable stereo attention, joint self-attention, FFN)
   update the queries;
5. refined joints (Eqs. 3-4): ``p = p~ + MLP_offset(LayerNorm(q_j))``.

Choices, each where the paper and EPFv1's description leave it open (EPFv1's released code where it exists):

* Backbone: the zoo's single-level backbone and 1x1 projection (``decoder.dim`` channels) shared with EPFv2, not
  EPFv1's light FPN at stride 4: the supplementary compares the pose heads "assuming a shared backbone". A finer map
  is a config switch (``backbone__feature_level``, e.g. -3 for ResNet-18's stride 8).
* The proposal MLP has EPFv1's code shape: two hidden GELU layers of ``epfv1.proposal_hidden_dim`` (1024) and the
  output layer (``epfv1.proposal_layers = 3``); the JQT MLP is three ReLU linears of width C (EPFv1's code).
* No gradient from the refinement to the proposal (``epfv1.detach_proposal``; Sec. 3.1 names this EPFv1's limitation 4).
* Supervision: the zoo's objective (Eq. 12 without its NLL term) on the proposal and on the last layer's joints, the
  same loss EPFv2 is trained with. EPFv1 itself supervises every PRFormer layer (an offset head per layer); here only
  the last layer has one, so no parameter is left without a gradient.
* The offset MLP's last layer starts at zero: an untrained model outputs its proposal (the zoo's ``kpt`` head does
  the same).
* Invalid anchors (behind the camera, outside the image) contribute nothing from that view
  (:mod:`~epfv2_zoo.layers.deformable_stereo_attention`).
* Streaming: frames are independent, so :meth:`forward_step` is the batch forward of one frame (state: the headset
  pose only, for the export wrappers' contract).
"""

from __future__ import annotations

import torch
from torch import nn

from epfv2_zoo.body import Skeleton
from epfv2_zoo.geometry.rig import RigBatch, normalize_pixels
from epfv2_zoo.layers.mlp import MLP
from epfv2_zoo.models.baselines.base import BaselineModel
from epfv2_zoo.models.config import EPFv2Config
from epfv2_zoo.models.epfv2 import EPFv2Output, StreamState

Tensor = torch.Tensor


class JointQueryEncoder(nn.Module):
    """EPFv1's joint query tokens (Eq. 2): ``(B, T, J, 3)`` proposal -> ``(B, T, J, C)``."""

    #: EPFv1 uses no auxiliary input (the export wrappers and input checks read this).
    needs_headset_pose = False

    def __init__(self, num_joints: int, dim: int) -> None:
        super().__init__()
        self.num_joints = num_joints
        self.mlp = MLP(4, dim, dim, num_layers=3, activation=nn.ReLU)
        self.register_buffer("eta", torch.arange(1, num_joints + 1, dtype=torch.float32) / num_joints,
                             persistent=False)

    def forward(self, proposal: Tensor) -> Tensor:
        eta = self.eta.to(proposal.dtype).reshape(1, 1, -1, 1).expand(*proposal.shape[:-1], 1)
        return self.mlp(torch.cat([eta, proposal], dim=-1))


class EPFv1(BaselineModel):
    """The EPFv1 network (plain ``nn.Module``); build it with :func:`epfv2_zoo.models.build.build_model`."""

    def __init__(self, cfg: EPFv2Config, *, skeleton: Skeleton, backbone: nn.Module, projection: nn.Module,
                 proposal_mlp: nn.Module, query: JointQueryEncoder, layers: nn.ModuleList,
                 offset_head: nn.Module) -> None:
        super().__init__(cfg, skeleton=skeleton, backbone=backbone, projection=projection)
        self.proposal_mlp = proposal_mlp
        self.query = query
        self.layers = layers
        self.offset_head = offset_head

    @property
    def parts(self) -> dict[str, nn.Module]:
        """The model's parts by name, for parameter and FLOP accounting (``epfv2 info``)."""
        heads = nn.ModuleDict({"proposal": self.proposal_mlp, "query": self.query, "offset": self.offset_head})
        return {"backbone": self.backbone, "neck": self.projection, "decoder": self.layers, "heads": heads}

    def forward(self, images, rig: RigBatch | None = None, world_from_headset: Tensor | None = None,
                subject: Tensor | None = None, frame_valid: Tensor | None = None) -> EPFv2Output:
        """Per-frame forward over clips; arguments as :meth:`epfv2_zoo.models.epfv2.EPFv2.forward` (``subject`` and
        ``frame_valid`` are accepted and unused: no identity input, no temporal model)."""
        images, rig, world_from_headset, subject, frame_valid = self.unpack(images, rig, world_from_headset,
                                                                            subject, frame_valid)
        self.validate_inputs(images, rig, world_from_headset, frame_valid)
        return self._run(images, rig, world_from_headset)

    def _run(self, images: Tensor, rig: RigBatch, world_from_headset: Tensor | None, projector=None) -> EPFv2Output:
        b, t = images.shape[:2]
        maps = self.encode_maps(images)  # (B, T, V, C, h, w)
        proposal = self.proposal_mlp(maps.mean(dim=(-2, -1)).flatten(2)).reshape(b, t, self.num_joints, 3)
        anchors_3d = proposal.detach() if self.cfg.epfv1.detach_proposal else proposal
        pixels, valid = self.project(rig, anchors_3d, projector)  # (B, T, V, J, 2) px, (B, T, V, J)
        anchors = normalize_pixels(pixels, rig.image_size[:, None, :, None, :].to(pixels.dtype))
        q = self.query(anchors_3d).flatten(0, 1)  # (B*T, J, C)
        feats = maps.flatten(0, 1)
        anchors, valid_n = anchors.flatten(0, 1), valid.flatten(0, 1)
        for layer in self.layers:
            q = layer(q, feats, anchors, valid_n)
        joints = anchors_3d + self.offset_head(q).reshape(b, t, self.num_joints, 3)
        return self.assemble(proposal, joints, rig, world_from_headset, pixels, valid)

    # ------------------------------------------------------------------------------------------------ streaming
    def init_stream_state(self, batch_size: int, device=None, dtype: torch.dtype = torch.float32) -> StreamState:
        """No history is needed; the state keeps EPFv2's fields so the tracker and the export wrappers take it."""
        return StreamState(caches=[], previous_pose=torch.eye(4, device=device, dtype=dtype).expand(batch_size, 4, 4),
                           has_previous=torch.zeros(batch_size, dtype=torch.bool, device=device))

    def forward_step(self, images: Tensor, rig: RigBatch, world_from_headset: Tensor | None, state: StreamState,
                     subject: Tensor | None = None, projector=None, validate: bool = True) -> tuple[EPFv2Output, StreamState]:
        """One frame ``images (B, V, C, H, W)``: the batch forward of that frame (T axis of 1) and the next state
        (``projector``: the tracker's prebuilt ``ViewProjector`` of ``rig``, or None)."""
        x, pose = images[:, None], None if world_from_headset is None else world_from_headset[:, None]
        if validate:  # False: a compiled tracker checked the frame before its graph
            self.validate_inputs(x, rig, pose, None)
        out = self._run(x, rig, pose, projector)
        prev, has_prev = self.next_pose(world_from_headset, state.previous_pose, state.has_previous)
        return out, StreamState(caches=[], previous_pose=prev, has_previous=has_prev, frames_seen=state.frames_seen + 1)
