"""A user's recording for ``epfv2 track``: frames of every camera, the rig, and the headset pose of every frame.

Two folder layouts (``layout=``):

* ``"frames"`` (the zoo's frame layout, what ``epfv2 synth --format frames`` writes)::

      <recording>/<frame>_cam0.jpg ... <frame>_cam{V-1}.jpg     one image per camera and frame (JPEG or PNG)

  frame names are ordered numerically when they are all numbers, else by name; ``pattern=`` changes the file names
  (``{frame}`` and ``{view}`` placeholders). Poses come from a poses file (:mod:`epfv2_zoo.tracking.poses`).
* ``"egobody3m"`` (EgoBody3M's layout)::

      <recording>/frameNNNN_cam{k}.jpg  <recording>/frameNNNN.json

  the poses are each frame JSON's ``world_from_headset_xf_cm`` (centimetres, converted to metres) unless a poses
  file is given.

:func:`open_recording` checks everything a run needs before any work, and refuses bad input with a message naming
the file: a folder without frames, a camera count that differs from the rig's, a frame without an image of every
camera, images that are not images or whose size differs from their rig camera's (mixed sizes), frames without a
pose, and poses that are not rigid transforms. Images are read only as headers here; a file that is truncated further
in fails when its frame is read, again naming it.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import torch
from PIL import Image, UnidentifiedImageError

from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.geometry.transforms import check_rigid
from epfv2_zoo.tracking.poses import PoseFrame, read_poses

Tensor = torch.Tensor
Layout = Literal["frames", "egobody3m"]
LAYOUTS = ("frames", "egobody3m")
PATTERNS = {"frames": "{frame}_cam{view}.jpg", "egobody3m": "frame{frame}_cam{view}.jpg"}
CM = 0.01


@dataclass
class Recording:
    """A checked recording: ``frames`` in order, the native ``rig`` and ``world_from_headset (T, 4, 4)`` (m, float64).

    Attributes:
        folder: the recording folder.
        frames: frame names as in the file names.
        frame_indices: frame numbers (the names when numeric, else positions).
        rig: the rig file's cameras at their native image sizes, in view order.
        world_from_headset: ``(T, 4, 4)`` headset poses (m).
        pattern: image file name pattern.
    """

    folder: Path
    frames: list[str]
    frame_indices: list[int]
    rig: Rig
    world_from_headset: Tensor
    pattern: str

    @property
    def num_frames(self) -> int:
        return len(self.frames)

    def image_path(self, frame: str, view: int) -> Path:
        return self.folder / self.pattern.format(frame=frame, view=view)


def _frame_regex(pattern: str) -> re.Pattern[str]:
    if "{frame}" not in pattern or "{view}" not in pattern:
        raise ValueError(f"pattern must contain {{frame}} and {{view}}, got {pattern!r}")
    head, tail = pattern.split("{frame}", 1)
    parts = [re.escape(p).replace(re.escape("{view}"), r"(?P<view>\d+)") for p in (head, tail)]
    return re.compile(f"^{parts[0]}(?P<frame>.+?){parts[1]}$")


def _index_frames(folder: Path, pattern: str, views: int) -> list[str]:
    regex = _frame_regex(pattern)
    found: dict[str, set[int]] = {}
    for p in folder.iterdir():
        m = regex.match(p.name)
        if m and p.is_file():
            found.setdefault(m.group("frame"), set()).add(int(m.group("view")))
    if not found:
        raise ValueError(f"no frames in {folder}: no file matches {pattern!r} (choose the layout with --layout, or "
                         "the file names with --pattern)")
    cameras = sorted(set().union(*found.values()))
    if cameras != list(range(views)):
        raise ValueError(f"{folder} has images of cameras {cameras}, but the rig lists {views} cameras "
                         f"(0..{views - 1}): the rig file does not describe this recording")
    frames = sorted(found, key=lambda f: (int(f), f) if all(x.isdigit() for x in found) else (0, f))
    incomplete = [f for f in frames if found[f] != set(range(views))]
    if incomplete:
        f = incomplete[0]
        missing = sorted(set(range(views)) - found[f])
        raise ValueError(f"frame {f!r} of {folder} has no image of camera(s) {missing} "
                         f"({folder / pattern.format(frame=f, view=missing[0])} is missing); "
                         f"{len(incomplete)} frame(s) are incomplete")
    return frames


def _check_image_headers(folder: Path, frames: list[str], pattern: str, rig: Rig) -> None:
    """Every image opens as an image of its camera's size (headers only: fast, decodes nothing)."""
    for view, cam in enumerate(rig.cameras):
        for f in frames:
            path = folder / pattern.format(frame=f, view=view)
            try:
                with Image.open(path) as img:
                    size = img.size
            except (OSError, UnidentifiedImageError) as e:
                raise ValueError(f"cannot read image file {path}: {e}") from None
            if size != (cam.width, cam.height):
                raise ValueError(f"image file {path} is {size[0]}x{size[1]} (W x H), but camera {view} "
                                 f"({cam.name!r}) of the rig is {cam.width}x{cam.height}: mixed image sizes are "
                                 "refused (resize the recording or fix the rig file)")


def _egobody3m_poses(folder: Path, frames: list[str]) -> Tensor:
    poses = []
    for f in frames:
        path = folder / f"frame{f}.json"
        if not path.is_file():
            raise ValueError(f"frame {f!r} has no pose: {path} is missing (or pass a poses file)")
        try:
            value = json.loads(path.read_text())["world_from_headset_xf_cm"]
            pose = torch.tensor(value, dtype=torch.float64)
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{path}: no readable 4x4 'world_from_headset_xf_cm' ({e})") from None
        if pose.shape != (4, 4):
            raise ValueError(f"{path}: 'world_from_headset_xf_cm' must be 4x4, got {tuple(pose.shape)}")
        pose[:3, 3] *= CM
        check_rigid(pose, name=f"{path}: world_from_headset_xf_cm", atol=1e-3)
        poses.append(pose)
    return torch.stack(poses)


def open_recording(folder: str | Path, rig_file: str | Path, poses_file: str | Path | None = None, *,
                   layout: Layout = "frames", pattern: str | None = None, pose_frame: PoseFrame = "zoo",
                   frame_timestamps: str | Path | None = None) -> Recording:
    """Index and check a recording (module docstring); ``ValueError`` naming the file on bad input."""
    folder = Path(folder)
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    if not folder.is_dir():
        raise ValueError(f"recording folder {folder} does not exist")
    if not Path(rig_file).is_file():
        raise ValueError(f"missing rig file {rig_file}")
    rig = Rig.load(rig_file)
    pattern = pattern or PATTERNS[layout]
    frames = _index_frames(folder, pattern, rig.num_views)
    _check_image_headers(folder, frames, pattern, rig)
    if poses_file is not None:
        poses = read_poses(poses_file, frames, sequence=folder.name, pose_frame=pose_frame,
                           frame_timestamps=frame_timestamps)
    elif layout == "egobody3m":
        poses = _egobody3m_poses(folder, frames)
    else:
        raise ValueError("a recording in the frames layout needs a poses file (--poses; formats: "
                         "epfv2_zoo/tracking/poses.py)")
    numeric = all(f.isdigit() for f in frames)
    indices = [int(f) for f in frames] if numeric else list(range(len(frames)))
    return Recording(folder=folder, frames=frames, frame_indices=indices, rig=rig, world_from_headset=poses,
                     pattern=pattern)
