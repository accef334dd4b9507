"""EgoBody3M's LSTM model (Zhao et al., ECCV 2024) from the zoo's parts: the Table 1 baseline.

What the sources give: EgoBody3M "models the temporal history of body motion using multi-view latent features" (its
abstract); the EPFv2 paper calls it "LSTM-based ... to leverage sequence-level multi-view features" (related work),
a temporal model (supplementary), whose pose heads count 14.96M parameters and 39.76G FLOPs "assuming a shared
backbone", with predictions in the headset frame converted to the world with the headset pose (Sec. 3.2.3). Everything
else below is a zoo choice, stated so it can be changed:

For a clip of T frames from V cameras:

1. per-view features: the zoo's shared backbone and 1x1 projection (``decoder.dim`` channels, GroupNorm), as EPFv2's;
2. per-view latent: each view's projected map, flattened ``(C * h * w)`` so the latent keeps *where* in the image a limb
   is (average pooling would discard it), through a Linear + GELU to ``lstm.latent_dim`` (256); one Linear per camera
   (``lstm.view_specific``: each fixed camera sees its own body region) -- most of the head's parameters are here;
3. the auxiliary token: the zoo's :class:`~epfv2_zoo.models.query.PoseQuery` (``query.kind: headset``: EPFv2's
   yaw-invariant headset pose and motion encoding, Eq. 6), so the baseline sees the same inputs as EPFv2;
   ``query.kind: image`` gives an images-only model;
4. the sequence model: concat(V latents, token) -> ``nn.LSTM`` (``lstm.num_layers`` = 2 layers of ``lstm.hidden_dim`` =
   512, unidirectional, so causal and streamable);
5. keypoint output: ``Linear(hidden, 3 J)`` -> ``(B, T, J, 3)`` (headset frame, m); world joints via the headset pose.

Training with the zoo's objective (Eq. 12 without its NLL term): a one-stage model, so its keypoints are both the
proposal and the refined pose; Eq. 12's proposal terms then repeat the refined ones, i.e. the loss is doubled, which
AdamW's updates do not depend on. ``frame_valid`` is not used: every frame passes through the LSTM (masked frames
still have images); their labels are masked out of the loss and metrics as for EPFv2. No uncertainty head.

FLOPs: torch's counter does not see ``nn.LSTM``; :func:`epfv2_zoo.models.efficiency.flops_per_call` adds its
multiply-adds (``2 * 4 * H * (I + H)`` per layer and step).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from epfv2_zoo.body import Skeleton
from epfv2_zoo.geometry.rig import RigBatch
from epfv2_zoo.models.baselines.base import BaselineModel
from epfv2_zoo.models.config import EPFv2Config
from epfv2_zoo.models.epfv2 import EPFv2Output
from epfv2_zoo.models.query import PoseQuery

Tensor = torch.Tensor


@dataclass
class LSTMState:
    """Streaming state: the LSTM's ``(layers, B, H)`` hidden and cell states and the previous headset pose."""

    hidden: Tensor
    cell: Tensor
    previous_pose: Tensor  # (B, 4, 4)
    has_previous: Tensor  # (B,) bool
    frames_seen: int = 0


class ViewLatents(nn.Module):
    """Per-view latent vectors: ``(B, T, V, C, h, w)`` maps -> ``(B, T, V * D)`` (module docstring, step 2)."""

    def __init__(self, in_features: int, latent_dim: int, num_views: int, view_specific: bool) -> None:
        super().__init__()
        self.num_views = num_views
        count = num_views if view_specific else 1
        self.linears = nn.ModuleList(nn.Linear(in_features, latent_dim) for _ in range(count))
        self.act = nn.GELU()

    def forward(self, maps: Tensor) -> Tensor:
        flat = maps.flatten(3)  # (B, T, V, C*h*w), channel-major as the map is stored
        views = [self.linears[v if len(self.linears) > 1 else 0](flat[:, :, v]) for v in range(self.num_views)]
        return self.act(torch.cat(views, dim=-1))


class EgoBody3MLSTM(BaselineModel):
    """The EgoBody3M LSTM network (plain ``nn.Module``); build it with :func:`epfv2_zoo.models.build.build_model`."""

    def __init__(self, cfg: EPFv2Config, *, skeleton: Skeleton, backbone: nn.Module, projection: nn.Module,
                 view_latents: ViewLatents, query: PoseQuery, lstm: nn.LSTM, head: nn.Linear) -> None:
        super().__init__(cfg, skeleton=skeleton, backbone=backbone, projection=projection)
        self.view_latents = view_latents
        self.query = query
        self.lstm = lstm
        self.head = head

    @property
    def parts(self) -> dict[str, nn.Module]:
        """The model's parts by name (``epfv2 info``): the "pose heads" of the supplementary are all but the backbone."""
        heads = nn.ModuleDict({"view_latents": self.view_latents, "query": self.query, "keypoints": self.head})
        return {"backbone": self.backbone, "neck": self.projection, "decoder": self.lstm, "heads": heads}

    def _inputs(self, images: Tensor, world_from_headset: Tensor | None, subject: Tensor | None,
                previous: Tensor | None = None, has_previous: Tensor | None = None) -> Tensor:
        """The LSTM's input sequence ``(B, T, V * D + C)``."""
        maps = self.encode_maps(images)  # (B, T, V, C, h, w)
        tokens = maps.flatten(4).transpose(-1, -2)  # (B, T, V, L, C), what PoseQuery's image kind pools
        token = self.query(tokens, world_from_headset, subject, previous=previous, has_previous=has_previous)
        return torch.cat([self.view_latents(maps), token], dim=-1)

    def _keypoints(self, hidden: Tensor) -> Tensor:
        return self.head(hidden).reshape(*hidden.shape[:2], self.num_joints, 3)

    def forward(self, images, rig: RigBatch | None = None, world_from_headset: Tensor | None = None,
                subject: Tensor | None = None, frame_valid: Tensor | None = None) -> EPFv2Output:
        """Causal forward over clips; arguments as :meth:`epfv2_zoo.models.epfv2.EPFv2.forward` (``frame_valid`` is
        checked and unused, module docstring). Each clip starts from a zero LSTM state."""
        images, rig, world_from_headset, subject, frame_valid = self.unpack(images, rig, world_from_headset,
                                                                            subject, frame_valid)
        self.validate_inputs(images, rig, world_from_headset, frame_valid)
        hidden, _ = self.lstm(self._inputs(images, world_from_headset, subject))
        joints = self._keypoints(hidden)
        return self.assemble(joints, joints, rig, world_from_headset)

    # ------------------------------------------------------------------------------------------------ streaming
    def init_stream_state(self, batch_size: int, device=None, dtype: torch.dtype = torch.float32) -> LSTMState:
        zeros = torch.zeros(self.lstm.num_layers, batch_size, self.lstm.hidden_size, device=device, dtype=dtype)
        return LSTMState(hidden=zeros, cell=zeros.clone(),
                         previous_pose=torch.eye(4, device=device, dtype=dtype).expand(batch_size, 4, 4),
                         has_previous=torch.zeros(batch_size, dtype=torch.bool, device=device))

    def forward_step(self, images: Tensor, rig: RigBatch, world_from_headset: Tensor | None, state: LSTMState,
                     subject: Tensor | None = None, projector=None, validate: bool = True) -> tuple[EPFv2Output, LSTMState]:
        """One frame ``images (B, V, C, H, W)``; equals :meth:`forward` on the whole sequence (same LSTM recurrence).
        ``projector``: the tracker's prebuilt ``ViewProjector`` of ``rig``, or None."""
        x = images[:, None]
        w = None if world_from_headset is None else world_from_headset[:, None]
        if validate:  # False: a compiled tracker checked the frame before its graph
            self.validate_inputs(x, rig, w, None)
        seq = self._inputs(x, w, subject, previous=state.previous_pose, has_previous=state.has_previous)
        hidden, (h, c) = self.lstm(seq, (state.hidden, state.cell))
        joints = self._keypoints(hidden)
        prev, has_prev = self.next_pose(world_from_headset, state.previous_pose, state.has_previous)
        return (self.assemble(joints, joints, rig, w, projector=projector),
                LSTMState(hidden=h, cell=c, previous_pose=prev, has_previous=has_prev,
                          frames_seen=state.frames_seen + 1))
