"""Frame-by-frame tracking with the temporal KV cache: ``model.stream(rig)``.

The tracker keeps the per-layer KV caches (the last ``window - 1`` frames) and the previous headset pose, so each
:meth:`StreamingTracker.step` costs one frame of compute; its outputs equal the causal batch forward of the same
frames, also past the window length.

``model.stream(rig, compile=True)`` runs the step's network part as one ``torch.compile`` graph. In eager mode a
decoder + heads step dispatches about 500 small operators whose per-call overhead, not their arithmetic, is the
frame's cost on a CPU (docs/results/decoder_step.md); inductor fuses them into a few C++ kernels.
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect

import torch

from epfv2_zoo.geometry.rig import Rig, RigBatch
from epfv2_zoo.geometry.rig_batch import ViewProjector
from epfv2_zoo.models.validation import check_features, check_frame_values, frame_value_stats

Tensor = torch.Tensor


def check_rig_fits(cfg, rig: Rig) -> None:
    """``ValueError`` unless ``rig`` has the model's view count, channels and input size (every camera)."""
    if rig.num_views != cfg.num_views:
        raise ValueError(f"rig {rig.name!r} has {rig.num_views} cameras, model {cfg.name!r} takes {cfg.num_views} "
                         "views (fine-tune for another camera count: epfv2_zoo.models.adapt)")
    if rig.channels != cfg.backbone.in_chans:
        raise ValueError(f"rig {rig.name!r} has {rig.channels}-channel images, model {cfg.name!r} takes "
                         f"{cfg.backbone.in_chans}")
    h, w = cfg.image_size
    wrong = [f"{c.name} {c.width}x{c.height}" for c in rig.cameras if (c.height, c.width) != (h, w)]
    if wrong:
        raise ValueError(f"rig {rig.name!r} cameras {', '.join(wrong)} (WxH) differ from the model's input {w}x{h}: "
                         f"resize the images and the rig (rig.resized({w}, {h}) keeps the calibration exact)")


def packed_state(state):
    """``state`` (dataclasses, named tuples and lists of tensors: ``StreamState``, ``LSTMState``) with every tensor
    copied to row-major strides. A compiled step specialises on strides, including those of size-1 dimensions
    (which ``contiguous()`` leaves alone); the step's own outputs (a KV cache sliced from its window, a broadcast
    identity pose at the start) would otherwise differ from frame to frame and recompile it."""
    if isinstance(state, Tensor):
        return state.clone(memory_format=torch.contiguous_format)
    if isinstance(state, list):
        return [packed_state(x) for x in state]
    if isinstance(state, tuple) and hasattr(state, "_fields"):  # KVCache
        return type(state)(*(packed_state(x) for x in state))
    if dataclasses.is_dataclass(state):
        return dataclasses.replace(state, **{f.name: packed_state(getattr(state, f.name))
                                             for f in dataclasses.fields(state)})
    return state


def row_major(x: Tensor | None) -> Tensor | None:
    """``x`` with row-major strides: a view when it is contiguous (where only the strides of size-1 dimensions can
    differ, and a compiled graph would still recompile for them), else a copy."""
    if x is None or not x.is_contiguous():
        return None if x is None else x.contiguous()
    strides = [1] * x.dim()
    for d in range(x.dim() - 2, -1, -1):
        strides[d] = strides[d + 1] * x.shape[d + 1]
    return x if list(x.stride()) == strides else x.as_strided(x.shape, strides)


def _ordinary(out):
    """``out`` (a dataclass of tensors made in inference mode) with each tensor cloned into an ordinary one."""
    return dataclasses.replace(out, **{f.name: getattr(out, f.name).clone() for f in dataclasses.fields(out)
                                       if isinstance(getattr(out, f.name), Tensor)})


class StreamingTracker:
    """Stateful wrapper over :meth:`EPFv2.forward_step` for one rig and a fixed batch size.

    What depends on the rig alone is done once here, not per frame: the rig's fit to the model is checked and its
    :class:`~epfv2_zoo.geometry.rig_batch.ViewProjector` (``camera_from_headset``, the camera models' validity
    constants) is built. Each frame's own inputs (images, headset pose) are still checked on every step.

    ``compile``: False runs the step eagerly. True compiles it with inductor (on a CPU: frozen weights and the C++
    wrapper, i.e. it needs a C++ compiler); a string names another ``torch.compile`` backend (``"eager"``
    checks the graph capture without code generation). The first step compiles (tens of seconds on a CPU); the
    graph holds the weights of that moment, so a step after the weights changed raises (build a new tracker). The
    frame gets the same checks and errors as in the eager step: its shapes before the graph, its values (image range,
    pose rigidity) computed inside it and checked before the new state is kept. Outputs equal the eager step's to
    float32 rounding.

    The eager step runs in ``torch.inference_mode`` and returns ordinary tensors (cloned out of it). The state it keeps
    (:attr:`state`: KV caches, previous pose) holds inference tensors: clone them before editing them in place or
    using them in an autograd graph.
    """

    def __init__(self, model, rig: Rig | RigBatch, batch_size: int = 1, compile: bool | str = False) -> None:
        self.model = model
        if isinstance(rig, Rig):
            check_rig_fits(model.cfg, rig)
            rig = rig.to_batch(batch_size)
        if rig.headset_from_camera.shape[0] != batch_size:
            raise ValueError(f"rig batch has {rig.headset_from_camera.shape[0]} samples, tracker batch_size={batch_size}")
        param = next(model.parameters())
        self.rig = rig.to(device=param.device, dtype=param.dtype)
        with torch.no_grad():
            self.projector = ViewProjector(self.rig)
        self.batch_size = batch_size
        #: EPFv2's step takes precomputed backbone features; a baseline's runs its own encoder.
        self._takes_features = "features" in inspect.signature(model.forward_step).parameters
        self.compiled = None
        if compile:
            self.compiled = self._compile(compile)
        self.reset()

    def _compile(self, backend: bool | str):
        """The compiled ``(images, pose, state, subject) -> (out, state)`` network step (``state.frames_seen`` is
        kept out of the graph: a Python int in it would be a constant, and every frame a recompilation)."""
        model, rig, projector = self.model, self.rig, self.projector
        if any(isinstance(m, torch.nn.RNNBase) for m in model.modules()):
            raise ValueError(f"model {model.cfg.name!r} has an LSTM, which torch.compile cannot capture in one graph: "
                             "track it without compile=True")
        self._weights = [(t, t._version) for t in (*model.parameters(), *model.buffers())]
        self._compiled_kinds: set = set()
        # One eager step on a blank frame first: it fills the constants the model builds lazily (FK level plans,
        # RoPE rotation matrices, positional encodings), so the graph reads them instead of tracing a cache miss
        # that the next call would fail the guard of, recompiling.
        param = next(model.parameters())
        h, w = model.cfg.image_size
        blank = torch.zeros(self.batch_size, model.cfg.num_views, model.cfg.backbone.in_chans, h, w,
                            device=param.device, dtype=param.dtype)
        pose = torch.eye(4, device=param.device, dtype=param.dtype).expand(self.batch_size, 4, 4)
        identity_dim = getattr(getattr(model.query, "cfg", None), "identity_dim", 0)
        subject = torch.zeros(self.batch_size, identity_dim, device=param.device) if identity_dim else None
        with torch.no_grad():
            model.forward_step(blank, rig, pose if model.query.needs_headset_pose else None,
                               model.init_stream_state(self.batch_size, param.device, param.dtype), subject,
                               projector=projector, validate=False)

        def step(images, world_from_headset, state, subject, features):
            extra = {} if features is None else {"features": features}
            out, new_state = model.forward_step(images, rig, world_from_headset, state, subject, projector=projector,
                                                validate=False, **extra)
            return out, packed_state(new_state), frame_value_stats(images, world_from_headset)

        if backend is True:
            on_cpu = next(model.parameters()).device.type == "cpu"
            options = {"freezing": True, "cpp_wrapper": True} if on_cpu else {"freezing": True}
            return torch.compile(step, backend="inductor", fullgraph=True, dynamic=False, options=options)
        return torch.compile(step, backend=backend, fullgraph=True, dynamic=False)

    def _compiled_step(self, images: Tensor, world_from_headset: Tensor | None, subject: Tensor | None, features):
        if any(t._version != v for t, v in self._weights):
            raise RuntimeError("the model's weights changed after this compiled tracker was built (its graph holds "
                               "the old ones): build a new one, model.stream(rig, compile=True)")
        self.model.validate_inputs(images[:, None], self.rig,
                                   None if world_from_headset is None else world_from_headset[:, None], None,
                                   values=False)
        check_subject = getattr(self.model.query, "check_subject", None)  # raised inside the graph, it would be
        if check_subject is not None:  # dynamo's error, not the user's
            check_subject(subject, images.shape[0])
        if features is not None:  # a wrong layout would fail inside the graph with dynamo's error
            check_features(self.model, features, images.shape[0])
        seen = self.state.frames_seen
        # Once a call of this kind has compiled, dynamo's guards (about 0.3 ms a frame on a CPU, a tenth of the
        # step) are skipped: the tracker fixes what they check (shapes, dtypes and strides of every input, the rig,
        # the weights); a new kind of call (features given or not, of another shape, ...) still runs them, since a
        # graph run on inputs of a shape it was not built for would read out of bounds.
        kind = (world_from_headset is None, self.model.training, torch.is_inference_mode_enabled(),
                *((None,) if subject is None else (subject.shape, subject.dtype)),
                *((None,) if features is None else ((f.shape, f.dtype) for f in features)))
        stance = (torch.compiler.set_stance(skip_guard_eval_unsafe=True) if kind in self._compiled_kinds
                  else contextlib.nullcontext())
        try:
            with stance:
                out, state, values = self.compiled(
                    row_major(images), row_major(world_from_headset), dataclasses.replace(self.state, frames_seen=0),
                    row_major(subject), None if features is None else tuple(row_major(f) for f in features))
        except torch._dynamo.exc.BackendCompilerFailed as err:
            raise RuntimeError(f"compiling the tracker's step failed ({type(err.inner_exception).__name__}: "
                               f"{err.inner_exception}); track without compile=True, or install a C++ compiler "
                               "for inductor") from err
        self._compiled_kinds.add(kind)
        check_frame_values(values)  # raises before the state is kept, as the eager step would have
        self.state = dataclasses.replace(state, frames_seen=seen + 1)
        return out

    def reset(self) -> None:
        """Forget the history: the next step starts a new sequence."""
        param = next(self.model.parameters())
        self.state = self.model.init_stream_state(self.batch_size, device=param.device, dtype=param.dtype)
        if self.compiled is not None:
            self.state = packed_state(self.state)

    @property
    def frames_seen(self) -> int:
        return self.state.frames_seen

    @torch.no_grad()
    def step(self, images: Tensor, world_from_headset: Tensor | None = None, subject: Tensor | None = None,
             features: tuple[Tensor, Tensor] | None = None):
        """Consume one frame and return its pose (an ``EPFv2Output`` with shapes ``(B, ...)``).

        Args:
            images: ``(V, C, H, W)`` or ``(B, V, C, H, W)`` in [0, 1].
            world_from_headset: ``(4, 4)`` or ``(B, 4, 4)`` (m), required by headset-query models.
            subject: ``(B, K)`` identity metadata when the model uses it.
            features: (EPFv2 models) this frame's ``model.encode(images[:, None])`` when the backbone ran
                elsewhere; None runs it here.
        """
        if features is not None and not self._takes_features:
            raise ValueError(f"model {self.model.cfg.name!r} runs its image encoder inside its step and takes no "
                             "features=: pass the images only")
        if images.dim() == 4:
            images = images[None]
        if world_from_headset is not None and world_from_headset.dim() == 2:
            world_from_headset = world_from_headset[None]
        param = next(self.model.parameters())
        images = images.to(device=param.device, dtype=param.dtype)
        if world_from_headset is not None:
            world_from_headset = world_from_headset.to(device=param.device, dtype=param.dtype)
        if self.compiled is not None:
            return self._compiled_step(images, world_from_headset, subject, features).frame(0)
        extra = {} if features is None else {"features": features}
        # Inference mode skips the autograd and version-counter dispatch of every op, which no_grad still runs:
        # about 1.1x faster for the ~500 small ops of a decoder step (docs/results/decoder_step.md). The state stays an
        # inference tensor (only this tracker reads it); the outputs are cloned out of it into ordinary tensors,
        # which a caller may edit in place or use in an autograd graph.
        with torch.inference_mode():
            out, self.state = self.model.forward_step(images, self.rig, world_from_headset, self.state, subject,
                                                      projector=self.projector, **extra)
        return _ordinary(out.frame(0))
