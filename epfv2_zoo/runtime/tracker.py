"""``OnnxTracker``: ``step(images, world_from_headset)`` / ``reset()`` around a stream-mode ONNX file (numpy only).

The file's inputs and outputs are the stream wrapper's (:mod:`epfv2_zoo.export.wrappers`): this frame's images and
headset pose, the rig tensors (``params (B, V, P)``, ``image_size (B, V, 2)`` as (width, height) px,
``headset_from_camera (B, V, 4, 4)`` m), and the state (``previous_pose``, ``has_previous``, per temporal layer the
KV cache); every state input ``X`` has an output ``next_X`` that is fed back on the next frame. The export writes what
a runtime needs into the file's metadata (``epfv2.*`` keys): the state pairs, the rig tensors of the export rig, the
camera models per view and their parameter names.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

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
        path: the ``.onnx`` file written by ``epfv2 export ... --mode stream`` (float32 or int8).
        rig: another calibration of the exported camera layout (a rig JSON file or mapping); default: the rig the
            file was exported with.
        batch_size: streams stepped together.
        threads: onnxruntime intra-op threads (default: onnxruntime's).
        providers: onnxruntime execution providers (default CPU).
    """

    def __init__(self, path: str | Path, rig: str | Path | dict | None = None, *, batch_size: int = 1,
                 threads: int | None = None, providers: list[str] | None = None) -> None:
        import onnxruntime as ort

        options = ort.SessionOptions()
        if threads is not None:
            options.intra_op_num_threads = int(threads)
        self.path = Path(path)
        self.session = ort.InferenceSession(str(self.path), options, providers=providers or ["CPUExecutionProvider"])
        meta = _metadata(self.session)
        if meta.get("epfv2.mode") != "stream":
            raise ValueError(f"{self.path} is not a stream-mode epfv2 export (mode {meta.get('epfv2.mode')!r}): "
                             "export it with `epfv2 export NAME --mode stream`")
        self.state_pairs: dict[str, str] = json.loads(meta["epfv2.state_pairs"])
        self.view_models: list[str] = json.loads(meta["epfv2.view_models"])
        self.inputs = {i.name: i for i in self.session.get_inputs()}
        self.output_names = [o.name for o in self.session.get_outputs()]
        self.batch_size = int(batch_size)
        images = self.inputs["images"].shape  # (B, V, C, H, W)
        self.image_shape = tuple(int(d) for d in images[1:])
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

    def _check(self, images: np.ndarray, pose: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
        images = np.asarray(images)
        if images.ndim == 4:
            images = images[None]
        if images.shape != (self.batch_size, *self.image_shape):
            raise ValueError(f"images must be (B, V, C, H, W) = {(self.batch_size, *self.image_shape)}, "
                             f"got {images.shape}")
        if not np.issubdtype(images.dtype, np.floating):
            raise ValueError(f"images must be floating point in [0, 1], got {images.dtype} (8-bit: images / 255)")
        lo, hi = float(images.min()), float(images.max())
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0.0 or hi > 1.0:
            raise ValueError(f"images must be finite and in [0, 1], got values in [{lo:.4g}, {hi:.4g}]")
        if pose is None:
            if self.needs_pose:
                raise ValueError("this model builds its query from the headset pose: pass world_from_headset")
            return images.astype(np.float32), None
        pose = np.asarray(pose, np.float32)
        if pose.ndim == 2:
            pose = pose[None]
        if pose.shape != (self.batch_size, 4, 4):
            raise ValueError(f"world_from_headset must be (B, 4, 4) = {(self.batch_size, 4, 4)}, got {pose.shape}")
        return images.astype(np.float32), pose

    def step(self, images: np.ndarray, world_from_headset: np.ndarray | None = None) -> OnnxStepOutput:
        """Consume one frame: ``images (V, C, H, W)`` or ``(B, V, C, H, W)`` in [0, 1], ``world_from_headset
        (4, 4)`` or ``(B, 4, 4)`` (m); returns its pose."""
        images, pose = self._check(images, world_from_headset)
        feed = {"images": images, **self.rig, **self.state}
        if self.needs_pose:
            feed["world_from_headset"] = pose
        outputs = dict(zip(self.output_names, self.session.run(self.output_names, feed)))
        self.state = {inp: outputs[out] for out, inp in self.state_pairs.items()}
        self.frames_seen += 1
        return OnnxStepOutput(joints_headset=outputs["joints_headset"], proposal=outputs["proposal"],
                              joints_world=outputs.get("joints_world"), cholesky=outputs.get("cholesky"))
