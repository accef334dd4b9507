"""The predictions file of ``epfv2 track``: one recording's poses, frame by frame, as ``.npz`` or JSON.

Frames: ``*_headset`` in the model's headset frame (x left, y up, z forward), ``*_world`` in the world frame of the
poses file; metres throughout. ``.npz`` keys (T frames, J joints):

==================  ====================  ======================================================================
key                 shape / dtype         meaning
==================  ====================  ======================================================================
format              () str                ``"epfv2_zoo.track/1"``
model               () str                the weight name or path the predictions came from
skeleton            () str                skeleton registry name (``epfv2_zoo.body.get_skeleton``)
joint_names         (J,) str              joint names, in the joints axis order
frames              (T,) str              frame names (as in the image file names)
frame_indices       (T,) int64            frame numbers (the names when numeric, else positions)
world_from_headset  (T, 4, 4) float64     the input headset poses (m)
joints_headset      (T, J, 3) float32     refined joints, headset frame
joints_world        (T, J, 3) float32     refined joints, world frame
proposal_headset    (T, J, 3) float32     the proposal stage's joints, headset frame
joint_rotations     (T, J, 3, 3) float32  global joint orientations, headset frame (FK head models only)
body_scales         (T, J) float32        per-bone scales (FK head models only)
cholesky            (T, J, 3, 3) float32  lower-triangular ``L`` of each joint's covariance ``L L^T`` (m^2)
joint_std           (T, J) float32        sqrt(trace(L L^T) / 3): one number per joint, m
==================  ====================  ======================================================================

The JSON file holds the same information (fields with no value are omitted): ``{"format", "model", "skeleton",
"joint_names", "units": "m", "frames": [{"frame", "index", "world_from_headset", "joints_headset", "joints_world",
"joint_rotations"?, "body_scales"?, "joint_std"?}, ...]}``; the Cholesky factors stay in the ``.npz``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

FORMAT = "epfv2_zoo.track/1"
OPTIONAL = ("proposal_headset", "joint_rotations", "body_scales", "cholesky", "joint_std")


@dataclass
class TrackOutput:
    """A recording's predictions (shapes and frames in the module table)."""

    model: str
    skeleton: str
    joint_names: list[str]
    frames: list[str]
    frame_indices: np.ndarray
    world_from_headset: np.ndarray
    joints_headset: np.ndarray
    joints_world: np.ndarray
    proposal_headset: np.ndarray | None = None
    joint_rotations: np.ndarray | None = None
    body_scales: np.ndarray | None = None
    cholesky: np.ndarray | None = None
    joint_std: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        return len(self.frames)

    def save(self, path: str | Path) -> Path:
        """Write ``.npz`` or ``.json`` (by suffix; module docstring)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".npz":
            arrays = {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}
            arrays.update(format=np.array(FORMAT), model=np.array(self.model), skeleton=np.array(self.skeleton),
                          joint_names=np.array(self.joint_names), frames=np.array(self.frames))
            with open(path, "wb") as f:
                np.savez_compressed(f, **arrays)
        elif path.suffix == ".json":
            path.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        else:
            raise ValueError(f"predictions file {path}: the suffix must be .npz or .json")
        return path

    def to_json(self) -> dict:
        def rounded(x: np.ndarray) -> list:
            return np.round(x.astype(np.float64), 6).tolist()

        frames = []
        for t, name in enumerate(self.frames):
            item = {"frame": name, "index": int(self.frame_indices[t]),
                    "world_from_headset": rounded(self.world_from_headset[t]),
                    "joints_headset": rounded(self.joints_headset[t]), "joints_world": rounded(self.joints_world[t])}
            for key in ("joint_rotations", "body_scales", "joint_std"):
                value = getattr(self, key)
                if value is not None:
                    item[key] = rounded(value[t])
            frames.append(item)
        return {"format": FORMAT, "model": self.model, "skeleton": self.skeleton, "joint_names": self.joint_names,
                "units": "m", "frames": frames}

    @classmethod
    def load(cls, path: str | Path) -> "TrackOutput":
        """Read a ``.npz`` written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as data:
            if "format" not in data.files or str(data["format"]) != FORMAT:
                raise ValueError(f"{path}: not an epfv2 track predictions file ({FORMAT})")
            values = {f.name: data[f.name] for f in fields(cls) if f.name in data.files}
        values["model"], values["skeleton"] = str(values["model"]), str(values["skeleton"])
        values["joint_names"] = [str(n) for n in values["joint_names"]]
        values["frames"] = [str(n) for n in values["frames"]]
        return cls(**values)
