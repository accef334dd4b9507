"""Split deployment: the backbone and the decoder step as two ONNX graphs (``--mode encoder`` / ``--mode decoder``).

A headset that runs the image backbone on one engine (an NPU, a DSP, another process) and the pose decoder on the CPU
needs the stream-mode step (:class:`~epfv2_zoo.export.wrappers.StreamExportWrapper`) cut at ``model.encode``:

* :class:`EncoderExportWrapper`: this frame's ``images (B, V, C, H, W)`` in [0, 1] -> ``features (B, V, L, C)``, the
  backbone and the feature projection (``model.encode``) of every view, L = tokens per view;
* :class:`DecoderExportWrapper`: ``features (B, V, L, C)`` in place of the images, then the stream wrapper's inputs
  (headset pose, rig tensors, state) -> its outputs (this frame's pose and ``next_<state>``). The image positional
  encoding Psi ``(L, C)`` depends only on the feature map's size, so it is a constant of the graph.

Encoder then decoder gives the stream-mode step's outputs to 1e-4 (``tests/test_export.py``; without torch,
``tests/test_runtime.py``). Only EPFv2 splits: a
Table 1 baseline runs its own encoder inside its step (its ``forward_step`` takes no ``features``).
"""

from __future__ import annotations

import inspect

import torch

from epfv2_zoo.export.device import model_device
from epfv2_zoo.export.wrappers import ClipExportWrapper, StreamExportWrapper, _ExportWrapper
from epfv2_zoo.geometry.rig import Rig, RigBatch
from epfv2_zoo.models.epfv2 import EPFv2

Tensor = torch.Tensor


def check_splittable(model: EPFv2) -> None:
    """``ValueError`` for a model whose step cannot take precomputed features (a baseline's runs its own encoder)."""
    if "features" not in inspect.signature(model.forward_step).parameters:
        raise ValueError(f"model {model.cfg.name!r} runs its image encoder inside its step, so it cannot be split "
                         "into encoder and decoder graphs: export it with --mode stream")


@torch.no_grad()
def probe_features(model: EPFv2) -> tuple[Tensor, Tensor]:
    """``model.encode`` of one blank frame at the model's input size, in eval mode: ``(feats (1, 1, V, L, C),
    pos (L, C))``. Gives the graphs' feature layout and Psi (which depends on the feature map's size only)."""
    cfg = model.cfg
    param = next(model.parameters())
    h, w = cfg.image_size
    blank = torch.zeros(1, 1, cfg.num_views, cfg.backbone.in_chans, h, w, dtype=param.dtype, device=param.device)
    was_training = model.training
    model.eval()  # a blank frame must not move batch-norm statistics
    try:
        return model.encode(blank)
    finally:
        model.train(was_training)


class EncoderExportWrapper(_ExportWrapper):
    """``images (B, V, C, H, W)`` -> ``features (B, V, L, C)``: ``model.encode`` of one frame (module docstring)."""

    mode = "encoder"

    def __init__(self, model: EPFv2, rig: Rig | RigBatch) -> None:
        check_splittable(model)
        super().__init__(model, rig)
        #: ``(V, L, C)`` of the features output (the file's ``epfv2.features``).
        self.feature_shape = tuple(probe_features(model)[0].shape[2:])

    @property
    def input_names(self) -> list[str]:
        return ["images"]

    @property
    def output_names(self) -> list[str]:
        return ["features"]

    def flat_inputs(self, images: Tensor, *_unused) -> list[Tensor]:
        """The graph's one input; the pose, rig and state a stream step takes are not the encoder's."""
        return [images]

    def forward(self, images: Tensor) -> tuple[Tensor]:
        feats, _ = self.model.encode(images[:, None])
        return (feats[:, 0],)


class DecoderExportWrapper(StreamExportWrapper):
    """The stream step with ``features (B, V, L, C)`` (what the encoder graph returns) in place of the images; inputs
    in :attr:`input_names` order, outputs those of :class:`StreamExportWrapper`."""

    mode = "decoder"

    def __init__(self, model: EPFv2, rig: Rig | RigBatch) -> None:
        check_splittable(model)
        super().__init__(model, rig)
        feats, pos = probe_features(model)
        #: ``(V, L, C)`` of the features input (the file's ``epfv2.features``).
        self.feature_shape = tuple(feats.shape[2:])
        self.register_buffer("pos", pos.clone(), persistent=False)

    @property
    def input_names(self) -> list[str]:
        return self._leading_inputs("features") + self.state_names

    def flat_inputs(self, images: Tensor, world_from_headset: Tensor | None, rig: RigBatch,
                    subject: Tensor | None = None, state=()) -> list[Tensor]:
        """The graph inputs for a frame of images: the images are encoded by the model (as the encoder graph does)."""
        flat = super().flat_inputs(images, world_from_headset, rig, subject, state)
        with torch.no_grad():
            flat[0] = self.model.encode(images[:, None])[0][:, 0]
        return flat

    def forward(self, *inputs: Tensor) -> tuple[Tensor, ...]:
        features, pose, rig, subject, rest = self._split(inputs)
        return self._step(None, pose, rig, subject, rest, validate=False, features=(features[:, None], self.pos))


def make_wrapper(model: EPFv2, rig: Rig | RigBatch, mode: str) -> _ExportWrapper:
    """The wrapper for ``mode`` ``"clip"``, ``"stream"`` (:mod:`epfv2_zoo.export.wrappers`), ``"encoder"`` or
    ``"decoder"`` (this module), in eval mode, on the model's device (its baked rig layout moved there)."""
    wrappers = {w.mode: w for w in (ClipExportWrapper, StreamExportWrapper, EncoderExportWrapper,
                                    DecoderExportWrapper)}
    if mode not in wrappers:
        raise ValueError(f"mode must be one of {sorted(wrappers)}, got {mode!r}")
    return wrappers[mode](model, rig).to(model_device(model)).eval()
