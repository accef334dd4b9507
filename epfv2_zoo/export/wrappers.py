"""Export wrappers: :class:`~epfv2_zoo.models.epfv2.EPFv2` behind flat tensor inputs and outputs (segment-anything style).

ONNX graphs take and return plain tensors, so the wrappers unpack what the model takes as objects:

* the rig (:class:`~epfv2_zoo.geometry.rig.RigBatch`) becomes three tensors ``params (B, V, P)``,
  ``image_size (B, V, 2)`` (width, height in px) and ``headset_from_camera (B, V, 4, 4)`` (m). The camera-model
  of every view is **baked into the graph as a constant** (the per-model dispatch is Python control flow):
  an exported file serves one rig *layout* (which model each view uses), while calibrations (intrinsics,
  distortion, poses, image sizes) stay inputs and may differ per sample;
* the streaming state (:class:`~epfv2_zoo.models.epfv2.StreamState`) becomes explicit tensors, per temporal
  decoder layer ``i``: ``cache_keys_i`` / ``cache_values_i`` ``(B, H, window-1, Dh)`` and ``cache_valid_i``
  ``(B, window-1)`` bool, plus ``previous_pose (B, 4, 4)`` and ``has_previous (B,)`` bool; for the EgoBody3M LSTM
  baseline (:class:`~epfv2_zoo.models.baselines.lstm.LSTMState`) ``lstm_hidden`` / ``lstm_cell`` ``(B, layers, H)``
  (batch first, as every exported tensor) in place of the caches. Every state input ``X`` has an output ``next_X``;
  a runtime without Python feeds ``next_X`` back as ``X`` on the next frame; zeros are the empty state.

Outputs (headset frame: x left, y up, z forward; world frame: the dataset's; metres): ``joints_headset``,
``joints_world`` (models with a headset-pose query), ``proposal`` and ``cholesky`` (models with an uncertainty
head; ``covariance = L L^T``, m^2), shaped ``(B, T, J, 3)`` / ``(B, T, J, 3, 3)`` in clip mode and without the
``T`` axis in stream mode. The batch axis is dynamic; everything else is fixed at export time.

One export-friendly replacement lives here (the model's own code is used everywhere else; it reshapes rather than
``unflatten``s, so traced graphs keep a dynamic batch); the exported graph is checked against the eager library code
in ``tests/test_export.py``:

* :func:`project_to_views_static` — for rigs mixing camera models, ``rig_batch._per_model`` gathers each model's
  views with ``nonzero`` / ``index_select`` / ``index_copy`` and ``movedim(1, -3)``, which exports to an invalid
  ``Transpose`` (negative ``perm``); here the model of each view is a Python constant, so each view is projected
  by its own model with static slicing. Single-model rigs use the library path unchanged.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator, Sequence

import torch
from torch import nn

from epfv2_zoo.geometry.cameras import get_camera_model
from epfv2_zoo.geometry.cameras.base import in_image
from epfv2_zoo.geometry.rig import Rig, RigBatch
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform
from epfv2_zoo.layers.temporal_attention import KVCache
from epfv2_zoo.models.baselines.lstm import LSTMState
from epfv2_zoo.models.epfv2 import EPFv2, EPFv2Output, StreamState

Tensor = torch.Tensor

#: The rig tensors every exported graph takes, after the images (and the headset pose).
RIG_INPUTS = ("params", "image_size", "headset_from_camera")


def project_to_views_static(view_models: Sequence[str], rig: RigBatch, points_headset: Tensor) -> tuple[Tensor, Tensor]:
    """:func:`epfv2_zoo.geometry.rig.project_to_views` with the camera model of each view fixed in Python.

    Args:
        view_models: camera-model name of each of the V views (must agree with ``rig.model_ids``).
        rig: the batch's rigs, ``B`` samples of ``V`` views.
        points_headset: ``(B, *, J, 3)`` headset-frame points (m).

    Returns:
        pixels ``(B, *, V, J, 2)`` and valid ``(B, *, V, J)`` bool, as the library function.
    """
    params = rig.params.to(points_headset)
    extra = points_headset.dim() - 3
    lift = (slice(None),) + (None,) * extra  # (B, ...) -> (B, 1 x extra, ...)
    camera_from_headset = invert_transform(rig.headset_from_camera.to(points_headset))[lift]  # (B, 1.., V, 4, 4)
    points_cam = apply_transform(camera_from_headset, points_headset.unsqueeze(-3))  # (B, *, V, J, 3)
    pixels, valid = [], []
    for v, name in enumerate(view_models):
        cls = get_camera_model(name)
        uv, ok = cls.project(params[:, v, : cls.num_params()][lift], points_cam[..., v, :, :])
        pixels.append(uv)
        valid.append(ok)
    uv, ok = torch.stack(pixels, dim=-3), torch.stack(valid, dim=-2)
    size = rig.image_size.to(points_headset)[lift]  # (B, 1.., V, 2)
    return uv, ok & in_image(uv, size[..., 0], size[..., 1])


@contextlib.contextmanager
def _static_projection(view_models: tuple[str, ...]) -> Iterator[None]:
    """Route the model's projection through :func:`project_to_views_static` while tracing a mixed-model rig.

    ``EPFv2`` looks ``project_to_views`` up in its module at call time; swapping that name is the least
    invasive hook (not thread-safe: export from one thread at a time).
    """
    import epfv2_zoo.models.epfv2 as epfv2_module

    original = epfv2_module.project_to_views
    epfv2_module.project_to_views = functools.partial(project_to_views_static, view_models)
    try:
        yield
    finally:
        epfv2_module.project_to_views = original


class _ExportWrapper(nn.Module):
    """Shared parts: the baked rig layout, the model's optional inputs/outputs and the output flattening."""

    #: What ``export_onnx`` calls this graph (its ``mode`` argument and the file's ``epfv2.mode``).
    mode: str = ""

    def __init__(self, model: EPFv2, rig: Rig | RigBatch) -> None:
        super().__init__()
        if isinstance(rig, Rig):
            rig = rig.to_batch(1)
        if rig.num_views != model.cfg.num_views:
            raise ValueError(f"rig has {rig.num_views} views; model {model.cfg.name!r} takes {model.cfg.num_views}")
        ids = rig.model_ids[0]
        if rig.batch_size > 1 and not bool((rig.model_ids == ids).all()):
            raise ValueError("an exported graph serves one rig layout: every sample of the rig batch must use the "
                             "same camera model per view")
        self.model = model
        self.model_names = tuple(rig.model_names)
        #: Camera-model name of each view, baked into the graph.
        self.view_models = tuple(self.model_names[i] for i in ids.tolist())
        self.register_buffer("model_ids", ids.clone(), persistent=False)
        self.num_params = int(rig.params.shape[-1])
        self.needs_pose = model.query.needs_headset_pose
        self.identity_dim = model.cfg.query.identity_dim
        self.has_uncertainty = model.uncertainty_head is not None

    def _rig(self, params: Tensor, image_size: Tensor, headset_from_camera: Tensor) -> RigBatch:
        return RigBatch(model_ids=self.model_ids.expand(params.shape[0], -1), params=params, image_size=image_size,
                        headset_from_camera=headset_from_camera, model_names=self.model_names)

    def _projection(self) -> contextlib.AbstractContextManager:
        return _static_projection(self.view_models) if len(set(self.view_models)) > 1 else contextlib.nullcontext()

    def _leading_inputs(self, images: str) -> list[str]:
        names = [images] + (["world_from_headset"] if self.needs_pose else []) + list(RIG_INPUTS)
        return names + (["subject"] if self.identity_dim else [])

    @property
    def pose_outputs(self) -> list[str]:
        return ["joints_headset"] + (["joints_world"] if self.needs_pose else []) + ["proposal"] + (
            ["cholesky"] if self.has_uncertainty else [])

    def _flatten(self, out: EPFv2Output) -> list[Tensor]:
        flat = [out.joints_headset] + ([out.joints_world] if self.needs_pose else []) + [out.proposal]
        if self.has_uncertainty:
            flat.append(out.cholesky)
        return flat

    def flat_inputs(self, images: Tensor, world_from_headset: Tensor | None, rig: RigBatch,
                    subject: Tensor | None = None, state: Sequence[Tensor] = ()) -> list[Tensor]:
        """The graph inputs in :attr:`input_names` order (``state``: stream mode's flat state tensors)."""
        flat = [images] + ([world_from_headset] if self.needs_pose else [])
        flat += [rig.params, rig.image_size, rig.headset_from_camera] + ([subject] if self.identity_dim else [])
        return flat + list(state)

    def _split(self, inputs: Sequence[Tensor]) -> tuple[Tensor, Tensor | None, RigBatch, Tensor | None, list[Tensor]]:
        """images, pose, rig, subject and the remaining (state) tensors from the flat inputs."""
        it = iter(inputs)
        images = next(it)
        pose = next(it) if self.needs_pose else None
        rig = self._rig(next(it), next(it), next(it))
        subject = next(it) if self.identity_dim else None
        return images, pose, rig, subject, list(it)


class ClipExportWrapper(_ExportWrapper):
    """Batch (clip) forward with flat tensors; inputs in :attr:`input_names` order.

    ``images (B, T, V, C, H, W)`` in [0, 1], ``world_from_headset (B, T, 4, 4)`` (headset-query models),
    ``params (B, V, P)``, ``image_size (B, V, 2)``, ``headset_from_camera (B, V, 4, 4)``, ``subject (B, K)``
    (identity-conditioned models) -> the tensors of :attr:`output_names` (module docstring).
    """

    mode = "clip"

    @property
    def input_names(self) -> list[str]:
        return self._leading_inputs("images")

    @property
    def output_names(self) -> list[str]:
        return self.pose_outputs

    def forward(self, *inputs: Tensor) -> tuple[Tensor, ...]:
        images, pose, rig, subject, rest = self._split(inputs)
        if rest:
            raise ValueError(f"ClipExportWrapper takes {len(self.input_names)} inputs {self.input_names}")
        with self._projection():
            out = self.model(images, rig, pose, subject=subject)
        return tuple(self._flatten(out))


class StreamExportWrapper(_ExportWrapper):
    """One streaming step with the state as explicit tensors; inputs in :attr:`input_names` order.

    ``images (B, V, C, H, W)``, ``world_from_headset (B, 4, 4)``, the rig tensors, ``subject``, then the state:
    ``previous_pose (B, 4, 4)``, ``has_previous (B,)`` bool, and per temporal layer ``i`` ``cache_keys_i``,
    ``cache_values_i`` ``(B, H, window-1, Dh)``, ``cache_valid_i (B, window-1)`` bool (an LSTM model:
    ``lstm_hidden``, ``lstm_cell``). Outputs: this frame's pose tensors (no T axis), then ``next_<state name>`` for
    every state input, in the same order.
    """

    mode = "stream"

    def __init__(self, model: EPFv2, rig: Rig | RigBatch) -> None:
        super().__init__(model, rig)
        probe = model.init_stream_state(1)
        #: The model's recurrence is an LSTM (the EgoBody3M baseline) rather than KV caches.
        self.recurrent = isinstance(probe, LSTMState)
        caches = [] if self.recurrent else probe.caches
        #: Indices of the decoder layers that keep a KV cache (temporal attention).
        self.cache_layers = [i for i, c in enumerate(caches) if c is not None]
        self.num_layers = len(caches)

    @property
    def state_names(self) -> list[str]:
        names = ["previous_pose", "has_previous"]
        if self.recurrent:
            return names + ["lstm_hidden", "lstm_cell"]
        for i in self.cache_layers:
            names += [f"cache_keys_{i}", f"cache_values_{i}", f"cache_valid_{i}"]
        return names

    @property
    def input_names(self) -> list[str]:
        return self._leading_inputs("images") + self.state_names

    @property
    def output_names(self) -> list[str]:
        return self.pose_outputs + [f"next_{n}" for n in self.state_names]

    @property
    def state_pairs(self) -> dict[str, str]:
        """``{output name: input name}``: what to feed back on the next frame."""
        return {f"next_{n}": n for n in self.state_names}

    def state_to_tensors(self, state: StreamState | LSTMState) -> list[Tensor]:
        """A :class:`StreamState` (or ``LSTMState``) as the flat state tensors (:attr:`state_names` order)."""
        flat = [state.previous_pose, state.has_previous]
        if self.recurrent:  # nn.LSTM keeps (layers, B, H); exported tensors are batch first
            return flat + [state.hidden.transpose(0, 1), state.cell.transpose(0, 1)]
        for i in self.cache_layers:
            flat += list(state.caches[i])
        return flat

    def tensors_to_state(self, tensors: Sequence[Tensor]) -> StreamState | LSTMState:
        """Inverse of :meth:`state_to_tensors` (``frames_seen`` is not part of the exported state: 0)."""
        if len(tensors) != len(self.state_names):
            raise ValueError(f"expected {len(self.state_names)} state tensors {self.state_names}, got {len(tensors)}")
        if self.recurrent:
            hidden, cell = (t.transpose(0, 1).contiguous() for t in tensors[2:4])
            return LSTMState(hidden=hidden, cell=cell, previous_pose=tensors[0], has_previous=tensors[1])
        caches: list[KVCache | None] = [None] * self.num_layers
        for k, i in enumerate(self.cache_layers):
            caches[i] = KVCache(*tensors[2 + 3 * k: 5 + 3 * k])
        return StreamState(caches=caches, previous_pose=tensors[0], has_previous=tensors[1])

    def initial_state(self, batch_size: int) -> list[Tensor]:
        """The empty state (no history) as flat tensors."""
        param = next(self.model.parameters())
        return self.state_to_tensors(self.model.init_stream_state(batch_size, device=param.device, dtype=param.dtype))

    def forward(self, *inputs: Tensor) -> tuple[Tensor, ...]:
        images, pose, rig, subject, rest = self._split(inputs)
        return self._step(images, pose, rig, subject, rest)

    def _step(self, images: Tensor | None, pose: Tensor | None, rig: RigBatch, subject: Tensor | None,
              state: Sequence[Tensor], **step_kwargs) -> tuple[Tensor, ...]:
        """One ``model.forward_step`` on flat state tensors -> this frame's pose tensors, then the next state's."""
        with self._projection():
            out, new_state = self.model.forward_step(images, rig, pose, self.tensors_to_state(state), subject,
                                                     **step_kwargs)
        pose_out = [t[:, 0] for t in self._flatten(out)]
        return tuple(pose_out + self.state_to_tensors(new_state))
