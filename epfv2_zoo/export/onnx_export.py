"""Export an EPFv2 model to ONNX (TorchScript exporter, ``torch.onnx.export(dynamo=False)``) in clip or stream mode,
or as the stream step split at the backbone's features (encoder and decoder, :mod:`epfv2_zoo.export.split`).

The graph's inputs and outputs are those of :mod:`epfv2_zoo.export.wrappers` (flat tensors; the camera model of
every view baked in). Only the batch axis is dynamic. The file carries its contract as ONNX metadata
(``metadata_props``): ``epfv2.mode``, ``epfv2.model``, ``epfv2.weights`` (:func:`weights_fingerprint`),
``epfv2.view_models`` (JSON list), ``epfv2.frames``, ``epfv2.features`` (encoder and decoder: ``[V, L, C]``),
``epfv2.state_pairs`` (stream and decoder: JSON ``{output: input}`` to feed back each frame), ``epfv2.units`` and
``epfv2.frames_convention``, so a runtime without this package can use it.

The model is traced where its parameters are (the CPU or a GPU: the example inputs are moved there) with TF32 off
(:mod:`epfv2_zoo.export.device`); the graph does not depend on that device, its weights are copied out.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import torch

from epfv2_zoo.errors import require
from epfv2_zoo.export import MODES, PER_FRAME
from epfv2_zoo.export.device import exact_float32, model_device
from epfv2_zoo.export.inputs import random_clip
from epfv2_zoo.export.split import make_wrapper
from epfv2_zoo.export.wrappers import StreamExportWrapper
from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.models.streaming import check_rig_fits
from epfv2_zoo.models.epfv2 import EPFv2

Tensor = torch.Tensor

DEFAULT_OPSET = 17


@dataclass
class ExportedModel:
    """What :func:`export_onnx` wrote: the file, its mode, its I/O names and the input contract."""

    path: Path
    mode: str
    input_names: list[str]
    output_names: list[str]
    rig: Rig
    view_models: tuple[str, ...]
    views: int
    height: int
    width: int
    frames: int  # clip length T (1 in the per-frame modes)
    opset: int
    state_pairs: dict[str, str] = field(default_factory=dict)  # stream, decoder: {output name: input name}
    feature_shape: tuple[int, ...] | None = None  # encoder, decoder: (V, L, C) of the features between them


def _check_size(model: EPFv2, views: int | None, height: int | None, width: int | None) -> tuple[int, int, int]:
    cfg = model.cfg
    v = cfg.num_views if views is None else views
    h, w = cfg.image_size
    h, w = (h if height is None else height), (w if width is None else width)
    if (v, h, w) != (cfg.num_views, *cfg.image_size):
        raise ValueError(f"model {cfg.name!r} takes {cfg.num_views} views of (H, W) = {tuple(cfg.image_size)}, "
                         f"asked to export {v} views of {(h, w)}; build the model for that input "
                         "(create_model(name, num_views=..., image_size=...))")
    return v, h, w


def example_inputs(wrapper, rig: Rig, batch: int, frames: int, height: int, width: int,
                   seed: int = 0) -> list[Tensor]:
    """Flat inputs for ``wrapper`` (its ``input_names`` order) from :func:`random_clip`, on the device of its model:
    the whole clip in clip mode; its first frame (and the empty state) in the per-frame modes. Identity-conditioned
    models get ``subject = 1.7``."""
    clip = random_clip(rig, batch, frames, height, width, seed).to(model_device(wrapper.model))
    subject = default_subject(wrapper, batch)
    if wrapper.mode in PER_FRAME:
        images, pose = clip.frame(0)
        state = wrapper.initial_state(batch) if isinstance(wrapper, StreamExportWrapper) else []
        return wrapper.flat_inputs(images, pose, clip.rig, subject, state)
    return wrapper.flat_inputs(clip.images, clip.world_from_headset, clip.rig, subject)


def default_subject(wrapper, batch: int) -> Tensor | None:
    """``(B, K)`` identity metadata of 1.7 (e.g. height in m) for identity-conditioned models, else None; on the
    device of ``wrapper``'s model."""
    if not wrapper.identity_dim:
        return None
    return torch.full((batch, wrapper.identity_dim), 1.7, device=model_device(wrapper.model))


def export_onnx(model: EPFv2, path: str | Path, mode: str = "clip", *, views: int | None = None,
                height: int | None = None, width: int | None = None, frames: int | None = None,
                opset: int = DEFAULT_OPSET, rig: Rig | None = None) -> ExportedModel:
    """Write ``model`` (float32, eval mode) as an ONNX file with a dynamic batch axis.

    Args:
        model: the network, float32 (exported in eval mode; its training flag is restored afterwards), traced on the
            device it is on, TF32 off (module docstring).
        path: the ``.onnx`` file to write.
        mode: ``"clip"`` (``images (B, T, V, C, H, W)`` -> outputs ``(B, T, ...)``), ``"stream"`` (one frame plus
            the explicit state -> this frame's outputs and the next state; see :mod:`epfv2_zoo.export.wrappers`),
            ``"encoder"`` or ``"decoder"`` (the stream step split at the backbone's features:
            :mod:`epfv2_zoo.export.split`).
        views, height, width: the input contract; default (and must equal) the model config's.
        frames: clip length T (clip mode; default the temporal window, capped at ``max_frames``); fixed in the graph.
        opset: ONNX opset.
        rig: the rig whose camera-model layout is baked in (default: ``model.default_rig``, the cameras the model
            was trained with, so the graph carries their camera models; :func:`default_export_rig` gives pinhole
            cameras for a model without one).

    Raises:
        ValueError: bad mode, sizes that differ from the model's, or a rig that does not fit.
        MissingExtraError: onnx (the export extra) is not installed.
    """
    require("onnx")  # before the export, which can take minutes, not after it
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    v, h, w = _check_size(model, views, height, width)
    cfg = model.cfg
    if mode in PER_FRAME:
        if frames not in (None, 1):
            raise ValueError(f"{mode} mode exports one frame per call; got frames={frames}")
        t = 1
    else:
        t = min(cfg.decoder.window, cfg.max_frames) if frames is None else int(frames)
        if not 1 <= t <= cfg.max_frames:
            raise ValueError(f"frames must be in [1, {cfg.max_frames}] (the model's max_frames), got {frames}")
    if rig is None:
        rig = getattr(model, "default_rig", None)
        if rig is None:
            raise ValueError(f"model {cfg.name!r} has no default_rig: pass the rig whose camera models the graph "
                             "should carry (rig=Rig.load(...), or `epfv2 export --rig FILE`)")
        check_rig_fits(cfg, rig)
    if rig.num_views != v:
        raise ValueError(f"rig {rig.name!r} has {rig.num_views} cameras, the export takes {v} views")
    if rig.channels != cfg.backbone.in_chans:
        raise ValueError(f"rig has {rig.channels}-channel images; model {cfg.name!r} takes {cfg.backbone.in_chans}")
    dtypes = {p.dtype for p in model.parameters()}
    if dtypes != {torch.float32}:
        raise ValueError(f"export needs a float32 model, got parameters of {sorted(map(str, dtypes))}; call .float()")
    was_training = model.training
    with exact_float32():  # the decoder graph's constant Psi comes out of model.encode here
        wrapper = make_wrapper(model, rig, mode)
        inputs = example_inputs(wrapper, rig, batch=1, frames=t, height=h, width=w)
    names_in, names_out = wrapper.input_names, wrapper.output_names
    dynamic = {n: {0: "batch"} for n in names_in + names_out}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with torch.no_grad(), exact_float32(), warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            warnings.filterwarnings("ignore", message=".*Constant folding.*")
            warnings.simplefilter("ignore", DeprecationWarning)  # the legacy (TorchScript) exporter is chosen on purpose
            torch.onnx.export(wrapper, tuple(inputs), str(path), dynamo=False, opset_version=opset,
                              input_names=names_in, output_names=names_out, dynamic_axes=dynamic,
                              do_constant_folding=True)
    finally:
        model.train(was_training)
    state_pairs = wrapper.state_pairs if isinstance(wrapper, StreamExportWrapper) else {}
    exported = ExportedModel(path=path, mode=mode, input_names=names_in, output_names=names_out, rig=rig,
                             view_models=wrapper.view_models, views=v, height=h, width=w, frames=t, opset=opset,
                             state_pairs=state_pairs, feature_shape=getattr(wrapper, "feature_shape", None))
    _write_metadata(exported, cfg.name, weights_fingerprint(model))
    return exported


def weights_fingerprint(model: EPFv2) -> str:
    """The first 16 hex digits of a SHA-256 over the state dict (names, shapes and values, in order): an encoder
    and a decoder graph exported from the same weights carry the same one (``epfv2.weights``)."""
    digest = hashlib.sha256()
    for name, tensor in model.state_dict().items():
        digest.update(f"{name}{tuple(tensor.shape)}{tensor.dtype}".encode())
        digest.update(tensor.detach().cpu().reshape(-1).contiguous().view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()[:16]


def _write_metadata(exported: ExportedModel, model_name: str, weights: str) -> None:
    onnx = require("onnx")
    proto = onnx.load(str(exported.path))
    from epfv2_zoo.geometry.cameras import get_camera_model

    batch = exported.rig.to_batch(1)
    rig = {"params": batch.params.tolist(), "image_size": batch.image_size.tolist(),
           "headset_from_camera": batch.headset_from_camera.tolist()}
    names = {m: list(get_camera_model(m).param_names) for m in set(exported.view_models)}
    meta = {
        "epfv2.mode": exported.mode,
        "epfv2.rig": json.dumps(rig),  # the export rig's tensors: epfv2_zoo.runtime needs no torch to read them
        "epfv2.rig_name": exported.rig.name,
        "epfv2.param_names": json.dumps(names),
        "epfv2.model": model_name,
        "epfv2.weights": weights,
        "epfv2.view_models": json.dumps(list(exported.view_models)),
        "epfv2.frames": str(exported.frames),
        "epfv2.state_pairs": json.dumps(exported.state_pairs),
        "epfv2.units": "metres; image_size = (width, height) px; images in [0, 1]",
        "epfv2.frames_convention": "headset x left, y up, z forward; camera OpenCV; a_from_b maps b to a",
    }
    if exported.feature_shape is not None:  # the encoder's output shape is symbolic in its graph
        meta["epfv2.features"] = json.dumps(list(exported.feature_shape))
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(proto, str(exported.path))
