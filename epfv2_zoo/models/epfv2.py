"""EgoPoseFormer v2: the composition root (Sec. 3.2, Fig. 2).

:class:`EPFv2` receives its parts (backbone, feature projection, positional encoding, query encoder, the two decoder
stages and the heads) already built; :func:`epfv2_zoo.models.build.build_epfv2` builds them from a typed config.

Data flow for a clip of T frames from V cameras (B = batch, C = embedding width, L = tokens per view):

1. every view of every frame goes through the shared backbone -> features ``(B, T, V, L, C)`` plus Psi ``(L, C)``;
2. the holistic query ``(B, T, C)`` is built from the headset pose (or learned / image features);
3. proposal stage: decoder layers conditioned on camera embeddings xi_v -> proposal keypoints (headset frame);
4. refinement stage: the proposal is projected into every view with the batch's rig; the normalised 2D keypoints of
   view v are encoded by an MLP and added to xi_v (Eq. 8); decoder layers -> refined pose (``kpt`` or ``param`` head)
   and per-joint uncertainty; world-frame joints through ``world_from_headset``.

Gradients flow from the refinement stage into the proposal stage (through the query token and the projected
keypoints): nothing is detached except, softly, the uncertainty head's input (``uncertainty_detach``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn

from epfv2_zoo.body import Skeleton
from epfv2_zoo.geometry.rig import RigBatch, normalize_pixels, project_to_views
from epfv2_zoo.geometry.rig_batch import ViewProjector
from epfv2_zoo.geometry.transforms import apply_transform
from epfv2_zoo.layers.cholesky import soft_detach
from epfv2_zoo.layers.mlp import MLP
from epfv2_zoo.models.config import EPFv2Config
from epfv2_zoo.models.heads import ProposalHead, RefineOutput, UncertaintyHead
from epfv2_zoo.models.query import PoseQuery
from epfv2_zoo.models.validation import check_features, validate_inputs

Tensor = torch.Tensor


@dataclass
class EPFv2Output:
    """Model outputs. Headset frame: x left, y up, z forward; metres. Shapes for a clip ``(B, T, ...)``."""

    proposal: Tensor  # (B, T, J, 3) proposal-stage keypoints, headset frame
    joints_headset: Tensor  # (B, T, J, 3) refined keypoints, headset frame
    joints_world: Tensor | None = None  # (B, T, J, 3) refined keypoints, world frame (when the headset pose is given)
    joint_rotations: Tensor | None = None  # (B, T, J, 3, 3) global joint orientations, headset frame (param head)
    local_rotations: Tensor | None = None  # (B, T, J, 3, 3) parent-relative rotations (param head)
    body_scales: Tensor | None = None  # (B, T, J) per-bone scales (param head)
    scale_vector: Tensor | None = None  # (B, T, S) body-scale vector (param head)
    headset_from_head: Tensor | None = None  # (B, T, 4, 4) (param head)
    uncertainty: Tensor | None = None  # (B, T, J, 6) raw uncertainty parameters s
    cholesky: Tensor | None = None  # (B, T, J, 3, 3) lower-triangular L, covariance = L L^T (m^2)
    proposal_2d: Tensor | None = None  # (B, T, V, J, 2) proposal projected into each view, pixels
    proposal_2d_valid: Tensor | None = None  # (B, T, V, J) bool

    def frame(self, index: int) -> "EPFv2Output":
        """The outputs of one frame, with the T axis removed: ``(B, ...)``."""
        values = {k: (v[:, index] if isinstance(v, Tensor) else v) for k, v in self.__dict__.items()}
        return EPFv2Output(**values)


@dataclass
class StreamState:
    """Explicit streaming state: one KV cache per temporal-attention layer and the previous headset pose."""

    caches: list = field(default_factory=list)  # per decoder layer: KVCache or None
    previous_pose: Tensor | None = None  # (B, 4, 4)
    has_previous: Tensor | None = None  # (B,) bool
    frames_seen: int = 0


class EPFv2(nn.Module):
    """The EPFv2 network (plain ``nn.Module``). Build it with :func:`epfv2_zoo.models.build.build_epfv2`."""

    def __init__(self, cfg: EPFv2Config, *, skeleton: Skeleton, backbone: nn.Module, projection: nn.Module,
                 position_encoding: nn.Module, query: PoseQuery, proposal_layers: nn.ModuleList,
                 refine_layers: nn.ModuleList, proposal_head: ProposalHead, refine_head: nn.Module,
                 uncertainty_head: UncertaintyHead | None) -> None:
        super().__init__()
        self.cfg = cfg
        self.skeleton = skeleton
        dim, v, j = cfg.decoder.dim, cfg.num_views, skeleton.num_joints
        self.backbone = backbone
        self.projection = projection
        self.position_encoding = position_encoding
        self.query = query
        self.proposal_layers = proposal_layers
        self.refine_layers = refine_layers
        self.proposal_head = proposal_head
        self.refine_head = refine_head
        self.uncertainty_head = uncertainty_head
        # Learnable camera embeddings xi_v, one set per stage (Eq. 8).
        self.camera_embedding_proposal = nn.Parameter(torch.randn(v, dim) * 0.02)
        self.camera_embedding_refine = nn.Parameter(torch.randn(v, dim) * 0.02)
        # Per view, per joint (x, y, visible) in normalised image coordinates -> C.
        self.projection_mlp = (MLP(j * 3, cfg.decoder.projection_hidden_dim, dim, num_layers=2)
                               if cfg.decoder.projection_condition else None)
        #: Soft-detach factor of the uncertainty head's input: 1 = fully detached, 0 = attached (set by training).
        self.uncertainty_detach: float = 0.0
        #: The camera rig (``epfv2_zoo.geometry.rig.Rig``) the model is meant for: the preset's rig from
        #: ``create_model``, ``rig.json`` from ``load``. ``stream()`` and ONNX export default to it.
        self.default_rig = None
        #: Where the weights came from (``epfv2_zoo.models.provenance.Provenance``), set by create_model / load.
        self.provenance = None

    # ----------------------------------------------------------------------------------------------------- parts
    @property
    def num_joints(self) -> int:
        return self.skeleton.num_joints

    @property
    def parts(self) -> dict[str, nn.Module]:
        """The model's parts by name, for parameter and FLOP accounting (``epfv2 info``)."""
        decoder = nn.ModuleDict({"proposal_layers": self.proposal_layers, "refine_layers": self.refine_layers})
        heads = nn.ModuleDict({k: m for k, m in {
            "query": self.query, "proposal": self.proposal_head, "refine": self.refine_head,
            "uncertainty": self.uncertainty_head, "projection_condition": self.projection_mlp}.items() if m is not None})
        return {"backbone": self.backbone, "neck": self.projection, "decoder": decoder, "heads": heads}

    def encode(self, images: Tensor) -> tuple[Tensor, Tensor]:
        """Images ``(B, T, V, Cin, H, W)`` in [0, 1] -> features ``(B, T, V, L, C)`` and Psi ``(L, C)``."""
        b, t, v = images.shape[:3]
        maps = self.projection(self.backbone(images.flatten(0, 2)))
        h, w = maps.shape[-2:]
        pos = self.position_encoding(h, w, device=maps.device, dtype=maps.dtype)
        feats = maps.flatten(2).transpose(1, 2).reshape(b, t, v, h * w, -1)  # reshape, not unflatten: traces with a dynamic batch
        return feats, pos

    def _refine_condition(self, proposal: Tensor, rig: RigBatch,
                          projector: ViewProjector | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """sigma_v of the refinement stage ``(B, T, V, C)`` and the projected proposal (pixels, valid).

        ``projector``: ``rig``'s :class:`ViewProjector` when already built (a tracker's); otherwise
        ``project_to_views`` (looked up at call time: the export wrappers swap it) builds one for this call.
        """
        b, t = proposal.shape[:2]
        cond = self.camera_embedding_refine.expand(b, t, -1, -1)
        pixels, valid = project_to_views(rig, proposal) if projector is None else projector.project(proposal)
        if self.projection_mlp is None:
            return cond, pixels, valid
        # Joints behind the camera or outside the image are encoded as (0, 0, 0); visible ones as (x, y, 1)
        # with (x, y) in [-1, 1] across the image.
        norm = normalize_pixels(pixels, rig.image_size[:, None, :, None, :].to(pixels.dtype))
        vis = valid.to(norm.dtype).unsqueeze(-1)
        enc = torch.cat([norm * vis, vis], dim=-1).flatten(-2)
        return cond + self.projection_mlp(enc), pixels, valid

    def _heads(self, q_ref: Tensor, world_from_headset: Tensor | None,
               pixels: Tensor, valid: Tensor, proposal: Tensor) -> EPFv2Output:
        if self.cfg.heads.refine == "kpt":
            ref: RefineOutput = self.refine_head(q_ref, proposal)
        else:
            ref = self.refine_head(q_ref)
        s = chol = None
        if self.uncertainty_head is not None:
            s, chol = self.uncertainty_head(soft_detach(q_ref, self.uncertainty_detach))
        world = None
        if world_from_headset is not None:
            world = apply_transform(world_from_headset.to(ref.joints.dtype), ref.joints)
        return EPFv2Output(
            proposal=proposal, joints_headset=ref.joints, joints_world=world, joint_rotations=ref.global_rotations,
            local_rotations=ref.local_rotations, body_scales=ref.body_scales, scale_vector=ref.scale_vector,
            headset_from_head=ref.headset_from_head, uncertainty=s, cholesky=chol, proposal_2d=pixels,
            proposal_2d_valid=valid)

    # ----------------------------------------------------------------------------------------------------- batch
    def forward(self, images, rig: RigBatch | None = None, world_from_headset: Tensor | None = None,
                subject: Tensor | None = None, frame_valid: Tensor | None = None) -> EPFv2Output:
        """Causal batch forward over clips.

        Args:
            images: ``(B, T, V, C, H, W)`` in [0, 1], or a batch object with ``images``, ``rig``,
                ``world_from_headset``, ``subject`` and ``frame_valid`` attributes (``epfv2_zoo.data.EgoBatch``).
            rig: the cameras of every sample (:class:`~epfv2_zoo.geometry.rig.RigBatch`).
            world_from_headset: ``(B, T, 4, 4)`` headset poses (m); required by the ``headset`` query.
            subject: ``(B, K)`` identity metadata when the config uses it.
            frame_valid: ``(B, T)`` bool; invalid frames are not attended to by later frames.
        """
        if hasattr(images, "images") and rig is None:
            batch = images
            images, rig = batch.images, batch.rig
            world_from_headset, subject, frame_valid = batch.world_from_headset, batch.subject, batch.frame_valid
        self.validate_inputs(images, rig, world_from_headset, frame_valid)
        b, t = images.shape[:2]
        feats, pos = self.encode(images)
        q = self.query(feats, world_from_headset, subject)
        cond = self.camera_embedding_proposal.expand(b, t, -1, -1)
        for layer in self.proposal_layers:
            q = layer(q, cond, feats, pos, frame_valid)
        proposal = self.proposal_head(q)
        cond, pixels, valid = self._refine_condition(proposal, rig)
        for layer in self.refine_layers:
            q = layer(q, cond, feats, pos, frame_valid)
        return self._heads(q, world_from_headset, pixels, valid, proposal)

    # ------------------------------------------------------------------------------------------------ streaming
    def init_stream_state(self, batch_size: int, device=None, dtype: torch.dtype = torch.float32) -> StreamState:
        caches = [layer.init_cache(batch_size, device=device, dtype=dtype)
                  for layer in [*self.proposal_layers, *self.refine_layers]]
        return StreamState(caches=caches, previous_pose=torch.eye(4, device=device, dtype=dtype).expand(batch_size, 4, 4),
                           has_previous=torch.zeros(batch_size, dtype=torch.bool, device=device))

    def forward_step(self, images: Tensor, rig: RigBatch, world_from_headset: Tensor | None, state: StreamState,
                     subject: Tensor | None = None, projector: ViewProjector | None = None, validate: bool = True,
                     features: tuple[Tensor, Tensor] | None = None) -> tuple[EPFv2Output, StreamState]:
        """One frame of causal inference with an explicit KV cache; equals :meth:`forward` on the whole sequence.

        Args:
            images: ``(B, V, C, H, W)``, or None with ``features`` given and ``validate=False`` (an exported decoder
                graph, :mod:`epfv2_zoo.export.split`, whose runtime checks its inputs); world_from_headset:
                ``(B, 4, 4)`` or None; state: from :meth:`init_stream_state` or the previous call.
            projector: ``ViewProjector(rig)`` built once for a stream of frames (what ``stream()``'s tracker
                passes), or None to build it in this call.
            validate: False skips :meth:`validate_inputs` (a compiled tracker checks the frame before the graph).
            features: this frame's ``model.encode(images[:, None])``, computed elsewhere (an encoder on another
                device, a benchmark of the decoder alone), or None to run the backbone here.

        Returns:
            This frame's outputs with a T axis of 1, and the new state.
        """
        if images is None and (features is None or validate):
            raise ValueError("forward_step needs this frame's images (images=None only with features= and "
                             "validate=False)")
        w = None if world_from_headset is None else world_from_headset[:, None]
        b = (features[0] if images is None else images).shape[0]
        if validate:
            self.validate_inputs(images[:, None], rig, w, None)
            if features is not None:
                check_features(self, features, b)
        feats, pos = self.encode(images[:, None]) if features is None else features
        q = self.query(feats, w, subject, previous=state.previous_pose, has_previous=state.has_previous)[:, 0]
        f = feats[:, 0]
        new_caches = []
        layers = [*self.proposal_layers, *self.refine_layers]
        cond = self.camera_embedding_proposal.expand(b, -1, -1)
        for i, layer in enumerate(self.proposal_layers):
            q, c = layer.step(q, cond, f, pos, state.caches[i])
            new_caches.append(c)
        proposal = self.proposal_head(q[:, None])
        cond_r, pixels, valid = self._refine_condition(proposal, rig, projector)
        for k, layer in enumerate(self.refine_layers):
            i = len(self.proposal_layers) + k
            q, c = layer.step(q, cond_r[:, 0], f, pos, state.caches[i])
            new_caches.append(c)
        assert len(new_caches) == len(layers)
        out = self._heads(q[:, None], w, pixels, valid, proposal)
        prev = world_from_headset if world_from_headset is not None else state.previous_pose
        has_prev = torch.ones_like(state.has_previous) if world_from_headset is not None else state.has_previous
        return out, StreamState(caches=new_caches, previous_pose=prev, has_previous=has_prev,
                                frames_seen=state.frames_seen + 1)

    def stream(self, rig=None, batch_size: int = 1, compile: bool | str = False) -> "StreamingTracker":
        """A frame-by-frame tracker for ``rig`` (a :class:`~epfv2_zoo.geometry.rig.Rig` or ``RigBatch``; default
        :attr:`default_rig`). ``compile``: run each step as one ``torch.compile`` graph (see
        :class:`~epfv2_zoo.models.streaming.StreamingTracker`)."""
        from epfv2_zoo.models.streaming import StreamingTracker

        if rig is None:
            rig = self.default_rig
        if rig is None:
            raise ValueError(f"model {self.cfg.name!r} has no default_rig: pass the rig of your headset, "
                             "model.stream(Rig.load('rig.json'))")
        return StreamingTracker(self, rig, batch_size=batch_size, compile=compile)

    # ----------------------------------------------------------------------------------------------- validation
    def validate_inputs(self, images: Tensor, rig: RigBatch | None, world_from_headset: Tensor | None,
                        frame_valid: Tensor | None, values: bool = True) -> None:
        """Raise ``ValueError`` with a clear message for inputs this model cannot take
        (:func:`epfv2_zoo.models.validation.validate_inputs`)."""
        validate_inputs(self, images, rig, world_from_headset, frame_valid, values)
