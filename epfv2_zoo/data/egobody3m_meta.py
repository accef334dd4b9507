"""Reading EgoBody3M per-frame metadata (``<seq>/frameNNNN.json``), shared by calibration and the data loader.

File format (``../shared/reference/datasets.md``): ``frame_index`` (int), ``annotation_level`` (int, 0 = good),
``world_from_headset_xf_cm`` (4x4, centimetres, maps headset points to the world), ``joint_positions_world_cm``
(26x3, cm) and ``projected_joint_positions_cam{k}_px`` for k = 0..3 (26x3 = u px, v px, camera-frame depth cm;
depth <= 0 is behind the camera, and u, v are then meaningless).

Everything returned is in metres, float64: the world is y-up, the headset frame x left / y up / z forward,
pixels follow :mod:`epfv2_zoo.geometry.cameras.base`. Camera images are ``width x height`` =
:data:`EGOBODY3M_IMAGE_SIZES` (cam0 and cam3 are the side cameras, cam1 and cam2 the front cameras).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from epfv2_zoo.geometry.transforms import apply_transform, check_rigid, cm_to_m, invert_transform

Tensor = torch.Tensor

EGOBODY3M_NUM_JOINTS = 26
EGOBODY3M_CAMERA_NAMES = ("cam0", "cam1", "cam2", "cam3")
#: ``(width, height)`` in pixels per camera index.
EGOBODY3M_IMAGE_SIZES = {0: (636, 480), 1: (1280, 1024), 2: (1280, 1024), 3: (636, 480)}
FRAME_GLOB = "frame[0-9][0-9][0-9][0-9].json"


@dataclass(frozen=True)
class EgoBody3MFrame:
    """One frame's metadata, converted to metres.

    ``world_from_headset (4, 4)``; ``joints_world (26, 3)``; ``projected (V, 26, 3)`` = per camera
    ``(u px, v px, depth m)`` (V = 4 for EgoBody3M; another headset in the same layout has its own count).
    """

    path: Path
    frame_index: int
    annotation_level: int
    world_from_headset: Tensor
    joints_world: Tensor
    projected: Tensor

    @property
    def joints_headset(self) -> Tensor:
        """``(26, 3)`` joints in the headset frame (m): the world joints mapped by ``inverse(world_from_headset)``."""
        return apply_transform(invert_transform(self.world_from_headset), self.joints_world)


def _matrix(path: Path, data: dict, key: str, shape: tuple[int, int]) -> Tensor:
    if key not in data:
        raise ValueError(f"{path}: missing key {key!r}")
    try:
        value = torch.tensor(data[key], dtype=torch.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: key {key!r} is not a numeric array: {e}") from None
    if tuple(value.shape) != shape:
        raise ValueError(f"{path}: key {key!r} must have shape {shape}, got {tuple(value.shape)}")
    if not torch.isfinite(value).all():
        raise ValueError(f"{path}: key {key!r} contains non-finite values")
    return value


def _integer(path: Path, data: dict, key: str) -> int:
    if key not in data:
        raise ValueError(f"{path}: missing key {key!r}")
    value = data[key]
    if not isinstance(value, int) or isinstance(value, bool):
        raise ValueError(f"{path}: key {key!r} must be an integer, got {value!r}")
    return value


def read_frame(path: str | Path, num_cameras: int = len(EGOBODY3M_CAMERA_NAMES)) -> EgoBody3MFrame:
    """Parse one ``frameNNNN.json`` with ``projected_joint_positions_cam{k}_px`` for ``k < num_cameras`` (4 in
    EgoBody3M; the same layout serves a headset with another camera count); ``ValueError`` naming the file (and key)
    on malformed content."""
    if num_cameras < 1:
        raise ValueError(f"num_cameras must be >= 1, got {num_cameras}")
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: malformed JSON: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    world_from_headset = cm_to_m(_matrix(path, data, "world_from_headset_xf_cm", (4, 4)))
    check_rigid(world_from_headset, name=f"{path}: world_from_headset_xf_cm")
    joints = _matrix(path, data, "joint_positions_world_cm", (EGOBODY3M_NUM_JOINTS, 3)) / 100.0
    projected = torch.stack([
        _matrix(path, data, f"projected_joint_positions_cam{k}_px", (EGOBODY3M_NUM_JOINTS, 3))
        for k in range(num_cameras)
    ])
    projected[..., 2] = projected[..., 2] / 100.0
    return EgoBody3MFrame(
        path=path,
        frame_index=_integer(path, data, "frame_index"),
        annotation_level=_integer(path, data, "annotation_level"),
        world_from_headset=world_from_headset,
        joints_world=joints,
        projected=projected,
    )


def list_frames(seq_dir: str | Path) -> list[Path]:
    """The sorted ``frameNNNN.json`` files of a sequence folder; ``ValueError`` if there are none."""
    seq_dir = Path(seq_dir)
    if not seq_dir.is_dir():
        raise ValueError(f"{seq_dir}: not a directory")
    files = sorted(seq_dir.glob(FRAME_GLOB))
    if not files:
        raise ValueError(f"{seq_dir}: no frameNNNN.json files")
    return files


def read_sequence(seq_dir: str | Path) -> list[EgoBody3MFrame]:
    """All frames of a sequence folder, in file order."""
    return [read_frame(f) for f in list_frames(seq_dir)]


def camera_correspondences(frames: Sequence[EgoBody3MFrame], camera: int) -> tuple[Tensor, Tensor, Tensor]:
    """3D-2D pairs of one camera over ``frames``, keeping only joints in front of it (depth > 0).

    Returns ``points_headset (N, 3)`` m, ``pixels (N, 2)`` px and ``depths (N,)`` m (camera-frame z), float64.
    """
    if camera not in EGOBODY3M_IMAGE_SIZES:
        raise ValueError(f"EgoBody3M camera index must be one of {sorted(EGOBODY3M_IMAGE_SIZES)}, got {camera}")
    if not frames:
        raise ValueError("camera_correspondences needs at least one frame")
    points = torch.cat([f.joints_headset for f in frames])
    proj = torch.cat([f.projected[camera] for f in frames])
    keep = proj[:, 2] > 0
    return points[keep], proj[keep, :2], proj[keep, 2]
