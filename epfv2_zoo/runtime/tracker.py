"""``OnnxTracker``: ``step(images, world_from_headset)`` / ``reset()`` around a stream-mode ONNX file (numpy only).

The file's inputs and outputs are the stream wrapper's (:mod:`epfv2_zoo.export.wrappers`): this frame's images (a
decoder-mode file, :mod:`epfv2_zoo.export.split`: the backbone's features instead, from :class:`OnnxEncoder` or an
engine of the user's) and headset pose, the rig tensors (``params (B, V, P)``, ``image_size (B, V, 2)`` as (width,
height) px, ``headset_from_camera (B, V, 4, 4)`` m), and the state (``previous_pose``, ``has_previous``, per
temporal layer the KV cache); every state input ``X`` has an output ``next_X`` that is fed back on the next frame. The export writes what
a runtime needs into the file's metadata (``epfv2.*`` keys): the state pairs, the rig tensors of the export rig, the
camera models per view and their parameter names.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from epfv2_zoo.errors import POSE_ATOL, POSE_NAME, require, rigidity_message

#: Graph inputs that describe the rig (after the images and the headset pose).
RIG_INPUTS = ("params", "image_size", "headset_from_camera")
_DTYPES = {"tensor(float)": np.float32, "tensor(bool)": np.bool_, "tensor(int64)": np.int64}


@dataclass
class OnnxStepOutput:
    """One frame's outputs (batch ``B`` first), named as ``EPFv2Output``'s: metres, headset frame x left, y up,
    z forward; ``joints_world`` in the world frame of the poses; ``cholesky`` the per-joint uncertainty factor."""

    joints_headset: np.ndarray  # (B, J, 3)
    proposal: np.ndarray  # (B, J, 3)
    joints_world: np.ndarray | None = None  # (B, J, 3)
    cholesky: np.ndarray | None = None  # (B, J, 3, 3)


def _metadata(session: Any) -> dict[str, str]:
    return dict(session.get_modelmeta().custom_metadata_map)


def _session(path: Path, threads: int | None, providers: list[str] | None, spinning: bool = True) -> Any:
    """A session; ``spinning=False`` stops its idle intra-op threads from busy-waiting, which a second session run
    right after it (a split export's encoder then decoder) would otherwise compete with for the cores."""
    ort = require("onnxruntime")

    if not path.is_file():
        raise FileNotFoundError(f"no ONNX file at {path} (write one with `epfv2 export NAME --out {path.name} --mode "
                                "stream`, or --mode encoder / decoder)")
    options = ort.SessionOptions()
    if threads is not None:
        options.intra_op_num_threads = int(threads)
    if not spinning:
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        return ort.InferenceSession(str(path), options, providers=providers or ["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime's own classes (InvalidProtobuf, InvalidGraph, Fail) are not importable API
        if type(err).__name__ in ("InvalidProtobuf", "InvalidGraph", "Fail", "InvalidArgument"):
            raise ValueError(f"{path} is not an ONNX model onnxruntime can read ({type(err).__name__}); write one "
                             f"with `epfv2 export NAME --out {path.name} --mode stream`") from None
        raise


def max_rigidity_error(transform: np.ndarray) -> float:
    """The largest deviation of ``(..., 4, 4)`` transforms from a rigid motion (the max of ``|R^T R - I|``,
    ``|det R - 1|`` and ``|last row - [0, 0, 0, 1]|``; NaN when an entry is not finite): numpy's twin of
    :func:`epfv2_zoo.geometry.transforms.max_rigidity_error`, which needs torch."""
    t = np.asarray(transform, np.float64)
    if t.size == 0:
        return 0.0
    if not np.isfinite(t).all():
        return float("nan")
    rot = t[..., :3, :3]
    ortho = np.abs(np.swapaxes(rot, -1, -2) @ rot - np.eye(3)).max(axis=(-1, -2))
    det = np.abs(np.linalg.det(rot) - 1.0)
    bottom = np.abs(t[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
    return float(np.maximum(np.maximum(ortho, det), bottom).max())


def _batched(array: Any, name: str, shape: tuple[int, ...], layout: str) -> np.ndarray:
    """``array`` with a batch axis (one is added to a single sample), checked to be ``shape``."""
    array = np.asarray(array)
    if array.ndim == len(shape) - 1:
        array = array[None]
    if array.shape != shape:
        raise ValueError(f"{name} must be {layout} = {shape}, got {array.shape}")
    return array


def check_images(images: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``images`` ``(B, V, C, H, W)`` (or one sample without B) as float32 of ``shape``; ``ValueError`` for a wrong
    shape, an integer dtype, or values outside [0, 1] or not finite."""
    images = _batched(images, "images", shape, "(B, V, C, H, W)")
    if not np.issubdtype(images.dtype, np.floating):
        raise ValueError(f"images must be floating point in [0, 1], got {images.dtype} (8-bit: images / 255)")
    lo, hi = float(images.min()), float(images.max())
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0.0 or hi > 1.0:
        raise ValueError(f"images must be finite and in [0, 1], got values in [{lo:.4g}, {hi:.4g}]")
    return images.astype(np.float32)


class OnnxEncoder:
    """The backbone of a split export: ``encoder(images)`` -> ``features (B, V, L, C)`` float32, what the
    decoder-mode file of the same weights takes (``epfv2 export NAME --mode encoder``).

    Args:
        path: the encoder ``.onnx`` file (float32 or int8); threads, providers: as :class:`OnnxTracker`'s.
        batch_size: frames encoded per call.
        spinning: let onnxruntime's idle threads busy-wait between calls (False when another session runs in
            between on the same cores: :class:`OnnxTracker` builds its ``encoder=`` path so).
    """

    def __init__(self, path: str | Path, *, batch_size: int = 1, threads: int | None = None,
                 providers: list[str] | None = None, spinning: bool = True) -> None:
        self.path = Path(path)
        self.session = _session(self.path, threads, providers, spinning)
        self.metadata = _metadata(self.session)
        if self.metadata.get("epfv2.mode") != "encoder":
            raise ValueError(f"{self.path} is not an epfv2 encoder export (mode {self.metadata.get('epfv2.mode')!r}):"
                             " export it with `epfv2 export NAME --mode encoder`")
        self.batch_size = int(batch_size)
        self.image_shape = (self.batch_size, *(int(d) for d in self.session.get_inputs()[0].shape[1:]))
        #: ``(V, L, C)`` of the features (in the metadata: the graph's output shape is symbolic).
        self.feature_shape = tuple(json.loads(self.metadata["epfv2.features"]))

    def __call__(self, images: Any) -> np.ndarray:
        """``images (V, C, H, W)`` or ``(B, V, C, H, W)`` in [0, 1] -> ``features (B, V, L, C)``."""
        (features,) = self.session.run(["features"], {"images": check_images(images, self.image_shape)})
        return features


def rig_tensors(rig: str | Path | dict, view_models: list[str], param_names: dict[str, list[str]],
                num_params: int) -> dict[str, np.ndarray]:
    """The rig inputs ``(1, V, ...)`` of a rig file (JSON; the format of :mod:`epfv2_zoo.geometry.rig`) or mapping,
    checked against the graph's camera models per view; ``ValueError`` naming what does not fit."""
    if not isinstance(rig, dict):
        path = Path(rig)
        try:
            rig = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"cannot read rig file {path} (the runtime reads JSON rigs): {e}") from None
    cameras = rig.get("cameras") if isinstance(rig, dict) else None
    if not isinstance(cameras, list) or len(cameras) != len(view_models):
        raise ValueError(f"the rig must list {len(view_models)} cameras (the graph's views), got "
                         f"{len(cameras) if isinstance(cameras, list) else cameras!r}")
    params = np.zeros((1, len(cameras), num_params), np.float32)
    size = np.zeros((1, len(cameras), 2), np.float32)
    pose = np.zeros((1, len(cameras), 4, 4), np.float32)
    for v, (cam, model) in enumerate(zip(cameras, view_models)):
        if cam.get("model") != model:
            raise ValueError(f"camera {v} of the rig is {cam.get('model')!r}, the graph was exported for {model!r} "
                             "there (export again with this rig: epfv2 export --rig FILE)")
        values = cam["params"]
        names = param_names[model]
        if isinstance(values, dict):
            values = [values[n] for n in names]
        if len(values) != len(names):
            raise ValueError(f"camera {v}: {model} takes {len(names)} parameters {names}, got {len(values)}")
        params[0, v, :len(values)] = values
        size[0, v] = (cam["width"], cam["height"])
        pose[0, v] = np.asarray(cam["headset_from_camera"], np.float32)
    return {"params": params, "image_size": size, "headset_from_camera": pose}


class OnnxTracker:
    """Frame-by-frame tracking with a stream-mode ONNX file (module docstring).

    Args:
        path: the ``.onnx`` file written by ``epfv2 export ... --mode stream`` (float32 or int8), or by ``--mode
            decoder`` (the step after the backbone: it takes ``step(features=...)``, or images with ``encoder``).
        rig: another calibration of the exported camera layout (a rig JSON file or mapping); default: the rig the
            file was exported with.
        encoder: a decoder-mode file's encoder (``--mode encoder`` of the same weights; a path or an
            :class:`OnnxEncoder`): ``step(images, ...)`` then runs both.
        batch_size: streams stepped together.
        threads: onnxruntime intra-op threads (default: onnxruntime's).
        providers: onnxruntime execution providers (default CPU).
    """

    def __init__(self, path: str | Path, rig: str | Path | dict | None = None, *,
                 encoder: str | Path | OnnxEncoder | None = None, batch_size: int = 1, threads: int | None = None,
                 providers: list[str] | None = None) -> None:
        self.path = Path(path)
        # two sessions in turn on the same cores: neither busy-waits between its calls
        self.session = _session(self.path, threads, providers, spinning=encoder is None)
        meta = _metadata(self.session)
        self.mode = meta.get("epfv2.mode")
        if self.mode not in ("stream", "decoder"):
            hint = (" (an encoder file goes to OnnxTracker(DECODER, encoder=...) or OnnxEncoder)"
                    if self.mode == "encoder" else "")
            raise ValueError(f"{self.path} is not a stream-mode epfv2 export (mode {self.mode!r}): "
                             f"export it with `epfv2 export NAME --mode stream` (or --mode decoder){hint}")
        self.state_pairs: dict[str, str] = json.loads(meta["epfv2.state_pairs"])
        self.view_models: list[str] = json.loads(meta["epfv2.view_models"])
        self.inputs = {i.name: i for i in self.session.get_inputs()}
        self.output_names = [o.name for o in self.session.get_outputs()]
        self.batch_size = int(batch_size)
        if self.mode == "stream" and encoder is not None:
            raise ValueError(f"{self.path} runs its own backbone (stream mode): encoder= is for a decoder-mode file")
        #: ``(B, V, L, C)`` of a decoder-mode file's features input (None in stream mode).
        self.feature_shape = (None if self.mode == "stream"
                              else (self.batch_size, *(int(d) for d in self.inputs["features"].shape[1:])))
        self.encoder = None if encoder is None else self._encoder(encoder, meta, threads, providers)
        #: ``(B, V, C, H, W)`` of the images ``step`` takes (None: a decoder-mode file without an encoder).
        self.image_shape = None
        if self.encoder is not None:
            self.image_shape = self.encoder.image_shape
        elif self.mode == "stream":
            self.image_shape = (self.batch_size, *(int(d) for d in self.inputs["images"].shape[1:]))
        if rig is None:
            if "epfv2.rig" not in meta:
                raise ValueError(f"{self.path} carries no rig (exported by an older epfv2_zoo): pass rig=FILE")
            rig_arrays = {k: np.asarray(v, np.float32) for k, v in json.loads(meta["epfv2.rig"]).items()}
        elif "params" in self.inputs:
            rig_arrays = rig_tensors(rig, self.view_models, json.loads(meta["epfv2.param_names"]),
                                     int(self.inputs["params"].shape[-1]))
        else:
            raise ValueError(f"{self.path} does not read a rig (its model uses none of the calibration): omit rig=")
        # only the rig tensors the graph reads (the exporter prunes inputs a model never uses)
        self.rig = {k: np.repeat(v[:1], self.batch_size, axis=0) for k, v in rig_arrays.items() if k in self.inputs}
        self.needs_pose = "world_from_headset" in self.inputs
        self.reset()

    @property
    def state_names(self) -> list[str]:
        return list(self.state_pairs.values())

    def reset(self) -> None:
        """Forget the history: the next step starts a new sequence (identity previous pose, empty caches)."""
        state = {}
        for name in self.state_names:
            node = self.inputs[name]
            shape = [self.batch_size] + [int(d) for d in node.shape[1:]]
            state[name] = np.zeros(shape, _DTYPES[node.type])
        state["previous_pose"] = np.broadcast_to(np.eye(4, dtype=np.float32), (self.batch_size, 4, 4)).copy()
        self.state = state
        self.frames_seen = 0

    def _encoder(self, encoder: str | Path | OnnxEncoder, meta: dict[str, str], threads: int | None,
                 providers: list[str] | None) -> OnnxEncoder:
        """The encoder, checked to be of this decoder's weights and to give the features it takes."""
        if not isinstance(encoder, OnnxEncoder):
            encoder = OnnxEncoder(encoder, batch_size=self.batch_size, threads=threads, providers=providers,
                                  spinning=False)
        if encoder.metadata.get("epfv2.weights") != meta.get("epfv2.weights"):
            raise ValueError(f"{encoder.path} and {self.path} were exported from different weights "
                             f"({encoder.metadata.get('epfv2.model')!r} {encoder.metadata.get('epfv2.weights')}, "
                             f"{meta.get('epfv2.model')!r} {meta.get('epfv2.weights')}): export both from one model")
        if encoder.batch_size != self.batch_size:
            raise ValueError(f"the encoder encodes batches of {encoder.batch_size} frames, the tracker steps "
                             f"batch_size={self.batch_size} streams: build both with the same batch_size")
        if (self.batch_size, *encoder.feature_shape) != self.feature_shape:
            raise ValueError(f"{encoder.path} gives features {(encoder.batch_size, *encoder.feature_shape)}, "
                             f"{self.path} takes {self.feature_shape}")
        return encoder

    def _pose(self, pose: Any) -> np.ndarray | None:
        if pose is None:
            if self.needs_pose:
                raise ValueError("this model builds its query from the headset pose: pass world_from_headset")
            return None
        pose = _batched(np.asarray(pose, np.float32), POSE_NAME, (self.batch_size, 4, 4), "(B, 4, 4)")
        message = rigidity_message(POSE_NAME, max_rigidity_error(pose), POSE_ATOL)
        if message:  # what the torch tracker refuses, refused here too
            raise ValueError(message)
        return pose

    def _frame_input(self, images: Any, features: Any) -> tuple[str, np.ndarray]:
        """The graph's frame input: ``("images", ...)`` (stream mode) or ``("features", ...)`` (decoder mode)."""
        if self.mode == "stream":
            if features is not None:
                raise ValueError(f"{self.path} runs its own backbone (stream mode) and takes no features=: pass the "
                                 "images (a decoder-mode export takes features)")
            if images is None:
                raise ValueError("pass this frame's images: step(images, world_from_headset)")
            return "images", check_images(images, self.image_shape)
        if (images is None) == (features is None):
            raise ValueError("a decoder-mode file takes this frame's features= (or images, with an encoder): pass "
                             "one of them" if images is None else "pass images or features=, not both")
        if images is not None:
            if self.encoder is None:
                raise ValueError(f"{self.path} is the decoder of a split export: pass step(features=...) from your "
                                 "encoder, or OnnxTracker(path, encoder=ENCODER.onnx) to pass images")
            return "features", self.encoder(images)
        features = _batched(features, "features", self.feature_shape, "(B, V, L, C)")
        if not np.issubdtype(features.dtype, np.floating) or not np.isfinite(features).all():
            raise ValueError(f"features must be finite floating-point values, got {features.dtype}"
                             + (" with NaN or inf" if np.issubdtype(features.dtype, np.floating) else ""))
        return "features", features.astype(np.float32)

    def step(self, images: Any = None, world_from_headset: Any = None, *, features: Any = None) -> OnnxStepOutput:
        """Consume one frame: ``images (V, C, H, W)`` or ``(B, V, C, H, W)`` in [0, 1] (a decoder-mode file:
        ``features (V, L, C)`` or ``(B, V, L, C)``, the encoder's output, or images with ``encoder=``),
        ``world_from_headset (4, 4)`` or ``(B, 4, 4)`` (m); returns its pose."""
        pose = self._pose(world_from_headset)  # before the frame: a bad pose costs no encoder call
        name, frame = self._frame_input(images, features)
        feed = {name: frame, **self.rig, **self.state}
        if self.needs_pose:
            feed["world_from_headset"] = pose
        outputs = dict(zip(self.output_names, self.session.run(self.output_names, feed)))
        self.state = {inp: outputs[out] for out, inp in self.state_pairs.items()}
        self.frames_seen += 1
        return OnnxStepOutput(joints_headset=outputs["joints_headset"], proposal=outputs["proposal"],
                              joints_world=outputs.get("joints_world"), cholesky=outputs.get("cholesky"))
