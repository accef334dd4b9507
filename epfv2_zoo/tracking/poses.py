"""Headset-pose files for ``epfv2 track``: ``world_from_headset`` per frame, in metres.

Accepted formats (the file suffix decides):

* **JSON** (``.json``): an object mapping each frame name (as in the image file names) to its 4x4
  ``world_from_headset`` (nested lists, metres, row-major)::

      {"0000": [[1, 0, 0, 0.1], [0, 1, 0, 1.6], [0, 0, 1, 0.0], [0, 0, 0, 1]], "0001": [...], ...}

  The frame-folder reader's ``{"<sequence>": {"<frame>": 4x4}}`` form is read too (the recording folder's name picks
  the sequence).
* **CSV by frame** (``.csv``, header ``frame,tx,ty,tz,qw,qx,qy,qz``): one row per frame, translation in metres and
  the rotation as a w-first quaternion (need not be normalised; it is).
* **CSV by time** (``.csv``, header ``timestamp,tx,ty,tz,qw,qx,qy,qz``), as an AR runtime or a SLAM system exports
  it at its own rate: each frame's pose is interpolated at the frame's timestamp (translation linearly, rotation by
  slerp). Frame timestamps are the frame names read as numbers (e.g. ``1700000000123456_cam0.jpg``), or come from a
  ``frame,timestamp`` CSV (``frame_timestamps=``); both in the same unit as the poses'. A frame outside the poses'
  time range has no pose (refused, never extrapolated).

Frames of the pose: ``pose_frame="zoo"`` (default) means the file's device frame is the zoo's headset frame (x left,
y up, z forward). ``"openxr"`` means x right, y up, z backward, the convention of OpenXR, ARKit and ARCore device
poses; it is converted (a 180-degree turn about y).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import torch

from epfv2_zoo.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix
from epfv2_zoo.geometry.transforms import check_rigid

Tensor = torch.Tensor
PoseFrame = Literal["zoo", "openxr"]
POSE_FRAMES = ("zoo", "openxr")
QUAT_COLUMNS = ("tx", "ty", "tz", "qw", "qx", "qy", "qz")
#: ``device_from_headset`` for a device frame of x right, y up, z backward (OpenXR / ARKit / ARCore).
OPENXR_FROM_HEADSET = torch.diag(torch.tensor([-1.0, 1.0, -1.0, 1.0], dtype=torch.float64))


def read_poses(path: str | Path, frames: Sequence[str], *, sequence: str | None = None, pose_frame: PoseFrame = "zoo",
               frame_timestamps: str | Path | None = None) -> Tensor:
    """``world_from_headset (T, 4, 4)`` float64 for ``frames`` (names, in order) from a poses file.

    Raises ``ValueError`` naming the file: unreadable, a frame without a pose (all of them listed, up to 5), a pose
    that is not rigid, an unknown ``pose_frame``.
    """
    path = Path(path)
    if pose_frame not in POSE_FRAMES:
        raise ValueError(f"pose frame {pose_frame!r} is not one of {list(POSE_FRAMES)}")
    if not path.is_file():
        raise ValueError(f"missing poses file {path}")
    if path.suffix.lower() == ".json":
        poses = _json_poses(path, frames, sequence)
    elif path.suffix.lower() == ".csv":
        poses = _csv_poses(path, frames, frame_timestamps)
    else:
        raise ValueError(f"poses file {path}: expected .json or .csv (format: epfv2_zoo/tracking/poses.py)")
    check_rigid(poses, name=f"poses file {path}", atol=1e-3)
    if pose_frame == "openxr":
        poses = poses @ OPENXR_FROM_HEADSET
    return poses


def _missing(path: Path, missing: list[str], total: int) -> ValueError:
    shown = ", ".join(missing[:5]) + (" ..." if len(missing) > 5 else "")
    return ValueError(f"poses file {path}: {len(missing)} of {total} frames have no pose ({shown})")


def _json_poses(path: Path, frames: Sequence[str], sequence: str | None) -> Tensor:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read poses file {path}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"poses file {path}: expected an object {{frame: 4x4}}")
    if data and all(isinstance(v, dict) for v in data.values()):  # {sequence: {frame: 4x4}}
        if sequence not in data:
            raise ValueError(f"poses file {path} is keyed by sequence ({', '.join(sorted(data)[:5])}) but has no "
                             f"entry for this recording {sequence!r}")
        data = data[sequence]
    missing = [f for f in frames if f not in data]
    if missing:
        raise _missing(path, missing, len(frames))
    out = []
    for f in frames:
        try:
            pose = torch.tensor(data[f], dtype=torch.float64)
        except (TypeError, ValueError):
            raise ValueError(f"poses file {path}: frame {f!r} is not a 4x4 numeric array") from None
        if pose.shape != (4, 4):
            raise ValueError(f"poses file {path}: frame {f!r} must be 4x4, got {tuple(pose.shape)}")
        out.append(pose)
    return torch.stack(out) if out else torch.zeros(0, 4, 4, dtype=torch.float64)


def _read_csv(path: Path, key: str) -> tuple[list[str], Tensor]:
    """``(keys, (N, 7) values)`` of a CSV with columns ``key`` + :data:`QUAT_COLUMNS`."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"cannot read poses file {path}: {e}") from None
    need = (key, *QUAT_COLUMNS)
    if not rows or any(c not in rows[0] for c in need):
        raise ValueError(f"poses file {path}: expected a header with the columns {','.join(need)}")
    keys, values = [], []
    for line, row in enumerate(rows, start=2):
        try:
            values.append([float(row[c]) for c in QUAT_COLUMNS])
        except (TypeError, ValueError):
            raise ValueError(f"poses file {path}, line {line}: non-numeric pose values") from None
        keys.append(row[key].strip())
    return keys, torch.tensor(values, dtype=torch.float64)


def _to_matrices(values: Tensor, path: Path) -> Tensor:
    """``(N, 7)`` translation + w-first quaternion -> ``(N, 4, 4)``."""
    q = values[:, 3:]
    norm = q.norm(dim=-1)
    if not torch.isfinite(values).all() or bool((norm < 1e-8).any()):
        raise ValueError(f"poses file {path}: non-finite values or a zero quaternion")
    out = torch.eye(4, dtype=torch.float64).repeat(len(values), 1, 1)
    out[:, :3, :3] = quaternion_to_matrix(q / norm[:, None])
    out[:, :3, 3] = values[:, :3]
    return out


def _csv_poses(path: Path, frames: Sequence[str], frame_timestamps: str | Path | None) -> Tensor:
    with open(path, newline="") as f:
        header = f.readline().strip().split(",")
    if header and header[0].strip() == "frame":
        keys, values = _read_csv(path, "frame")
        by_frame = dict(zip(keys, _to_matrices(values, path)))
        missing = [f for f in frames if f not in by_frame]
        if missing:
            raise _missing(path, missing, len(frames))
        return torch.stack([by_frame[f] for f in frames])
    if header and header[0].strip() == "timestamp":
        keys, values = _read_csv(path, "timestamp")
        times = _numbers(keys, path, "timestamp")
        order = torch.argsort(times)
        return _interpolate(times[order], values[order], _frame_times(frames, frame_timestamps), frames, path)
    raise ValueError(f"poses file {path}: the first column must be 'frame' or 'timestamp' (format: "
                     "epfv2_zoo/tracking/poses.py)")


def _numbers(texts: Sequence[str], path: Path | str, what: str) -> Tensor:
    try:
        return torch.tensor([float(t) for t in texts], dtype=torch.float64)
    except ValueError:
        bad = next(t for t in texts if not _is_float(t))
        raise ValueError(f"{path}: {what} {bad!r} is not a number") from None


def _is_float(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _frame_times(frames: Sequence[str], frame_timestamps: str | Path | None) -> Tensor:
    if frame_timestamps is None:
        if not all(_is_float(f) for f in frames):
            raise ValueError("the poses file is timestamped, but the frame names are not timestamps: pass a "
                             "frame,timestamp CSV (--frame-timestamps)")
        return _numbers(list(frames), "frame names", "frame name")
    path = Path(frame_timestamps)
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise ValueError(f"cannot read frame timestamps {path}: {e}") from None
    if not rows or "frame" not in rows[0] or "timestamp" not in rows[0]:
        raise ValueError(f"frame timestamps {path}: expected a header frame,timestamp")
    by_frame = {r["frame"].strip(): r["timestamp"] for r in rows}
    missing = [f for f in frames if f not in by_frame]
    if missing:
        raise ValueError(f"frame timestamps {path}: no timestamp for {len(missing)} frames ({', '.join(missing[:5])})")
    return _numbers([by_frame[f] for f in frames], path, "timestamp")


def _interpolate(times: Tensor, values: Tensor, at: Tensor, frames: Sequence[str], path: Path) -> Tensor:
    """Poses at times ``at`` from samples ``(times, values)``: lerp translation, slerp rotation; no extrapolation."""
    outside = [f for f, t in zip(frames, at.tolist()) if not times[0] <= t <= times[-1]]
    if outside:
        raise ValueError(f"poses file {path}: {len(outside)} of {len(frames)} frames fall outside the poses' time range "
                         f"[{times[0].item():.17g}, {times[-1].item():.17g}] and have no pose "
                         f"({', '.join(outside[:5])})")
    mats = _to_matrices(values, path)
    quats = matrix_to_quaternion(mats[:, :3, :3])
    hi = torch.searchsorted(times, at, right=False).clamp(1, len(times) - 1) if len(times) > 1 else \
        torch.zeros_like(at, dtype=torch.long)
    lo = (hi - 1).clamp(min=0)
    span = (times[hi] - times[lo]).clamp_min(1e-300)
    w = ((at - times[lo]) / span).clamp(0, 1) if len(times) > 1 else torch.zeros_like(at)
    out = torch.eye(4, dtype=torch.float64).repeat(len(at), 1, 1)
    out[:, :3, 3] = (1 - w)[:, None] * mats[lo, :3, 3] + w[:, None] * mats[hi, :3, 3]
    out[:, :3, :3] = quaternion_to_matrix(_slerp(quats[lo], quats[hi], w))
    return out


def _slerp(q0: Tensor, q1: Tensor, w: Tensor) -> Tensor:
    """Shortest-path spherical interpolation of unit quaternions ``(N, 4)`` at fractions ``w (N,)``."""
    dot = (q0 * q1).sum(-1)
    q1 = torch.where(dot[:, None] < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot)
    small = theta < 1e-6
    sin = torch.sin(theta).clamp_min(1e-12)
    a = torch.where(small, 1 - w, torch.sin((1 - w) * theta) / sin)
    b = torch.where(small, w, torch.sin(w * theta) / sin)
    q = a[:, None] * q0 + b[:, None] * q1
    return q / q.norm(dim=-1, keepdim=True)


def write_pose_csv(path: str | Path, frames: Sequence[str], world_from_headset: Tensor) -> Path:
    """Write the by-frame CSV format for ``frames`` and ``world_from_headset (T, 4, 4)`` (m)."""
    path = Path(path)
    q = matrix_to_quaternion(world_from_headset[:, :3, :3].double())
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("frame", *QUAT_COLUMNS))
        for name, pose, quat in zip(frames, world_from_headset.double(), q):
            w.writerow((name, *(repr(float(x)) for x in pose[:3, 3]), *(repr(float(x)) for x in quat)))
    return path


__all__ = ["POSE_FRAMES", "read_poses", "write_pose_csv"]
