"""Motion from a folder of mocap files (BVH, ASF/AMC), retargeted onto the synthetic subjects.

A file's joint positions (:func:`~epfv2_zoo.data.synthetic.bvh.load_bvh`,
:func:`~epfv2_zoo.data.synthetic.asf_amc.load_asf_amc`, resampled to 30 fps) are fitted once with
:func:`~epfv2_zoo.body.ik.fit_skeleton` (one body size for the whole clip), which turns them into local joint
rotations of the 26-joint body. A sequence then replays a window of those rotations through FK with the
sampled subject's bone scales, so its bone lengths are the subject's and constant; the pelvis path is scaled
by the subject's leg length over the performer's, turned and moved to a random start, and the clip is put on
the floor (the lowest contacts, over the clip, ``clearance`` above ``y = 0``; jumps keep their height).

Folder layout: ``*.bvh`` files and ``*.amc`` files with their skeleton (``<stem>.asf``, the CMU naming
``<subject>.asf`` for ``<subject>_<trial>.amc``, or the folder's only ``.asf``). An optional ``joint_map.json``
``{"bvh": {joint: node}, "asf": {joint: "bone" | "bone@fraction"}}`` says where each EgoBody3M joint sits on
the files' skeletons; ASF defaults to :data:`~epfv2_zoo.data.synthetic.asf_amc.CMU_JOINT_MAP`, BVH has no
default (node names differ between exporters).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from epfv2_zoo.body import EGOBODY3M_SKELETON, forward_kinematics
from epfv2_zoo.body.ik import fit_skeleton
from epfv2_zoo.data.synthetic.asf_amc import CMU_FPS, CMU_JOINT_MAP, load_asf_amc
from epfv2_zoo.data.synthetic.bvh import load_bvh
from epfv2_zoo.data.synthetic.motion import FPS, Motion, foot_clearance, mocap_kind_index
from epfv2_zoo.data.synthetic.motion_kinds import WIDE_CONTACT_JOINTS
from epfv2_zoo.data.synthetic.subject import Subject

Tensor = torch.Tensor

JOINT_MAP_FILE = "joint_map.json"
#: A fitted clip whose joints miss their targets by more than this on average (m) has a wrong joint map.
MAX_FIT_ERROR = 0.05
#: ... and so does one whose fitted bones are this many times shorter or longer than the template's (or the
#: file's units are wrong): human proportions vary far less.
MAX_BONE_SCALE = 2.5
_LEGS = [EGOBODY3M_SKELETON.joint_names.index(f"b_{s}_{j}") for s in ("l", "r") for j in ("leg", "foot_twist")]
_ROOT = EGOBODY3M_SKELETON.root


@dataclass
class RetargetedClip:
    """One mocap file on the 26-joint body at :data:`~epfv2_zoo.data.synthetic.motion.FPS`.

    Attributes:
        local_rotations: ``(F, 26, 3, 3)`` fitted local joint rotations.
        root_rotation: ``(F, 3, 3)`` world orientation of the root (file's axes, y up).
        pelvis: ``(F, 3)`` the root joint's world position (m).
        bone_scales: ``(26,)`` the performer's fitted bone scales.
        fit_error: mean distance of the fitted joints to the file's (m).
        source: the file.
    """

    local_rotations: Tensor
    root_rotation: Tensor
    pelvis: Tensor
    bone_scales: Tensor
    fit_error: float
    source: str

    @property
    def num_frames(self) -> int:
        return self.local_rotations.shape[0]


def _read_joint_map(folder: Path) -> dict:
    path = folder / JOINT_MAP_FILE
    if not path.exists():
        return {}
    try:
        maps = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(maps, dict) or set(maps) - {"bvh", "asf"}:
        raise ValueError(f'{path}: expected {{"bvh": {{...}}, "asf": {{...}}}}, got keys {list(maps)}')
    return maps


def _skeleton_file(amc: Path) -> Path:
    folder = amc.parent
    candidates = [folder / f"{amc.stem}.asf", folder / f"{amc.stem.split('_')[0]}.asf"]
    for path in candidates:
        if path.exists():
            return path
    every = sorted(folder.glob("*.asf"))
    if len(every) == 1:
        return every[0]
    raise ValueError(f"{amc}: no skeleton file; expected one of {[p.name for p in candidates]} or a single .asf "
                     "in the folder")


def find_motion_files(motion_dir: str | Path) -> list[Path]:
    """The ``.bvh`` and ``.amc`` files under ``motion_dir`` (recursively, sorted)."""
    folder = Path(motion_dir)
    if not folder.is_dir():
        raise ValueError(f"motion_dir {str(folder)!r} is not a folder")
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in (".bvh", ".amc"))
    if not files:
        raise ValueError(f"motion_dir {str(folder)!r} holds no .bvh or .amc files")
    return files


def load_motion_file(path: str | Path, amc_fps: float = CMU_FPS) -> Tensor:
    """EgoBody3M joint positions ``(T, 26, 3)`` (m, 30 fps) of one mocap file (module docstring layout)."""
    path = Path(path)
    maps = _read_joint_map(path.parent)
    if path.suffix.lower() == ".bvh":
        if "bvh" not in maps:
            raise ValueError(f"{path}: BVH node names differ between exporters; put a {JOINT_MAP_FILE} with a "
                             '"bvh" map {EgoBody3M joint: BVH node} next to it')
        return load_bvh(path, maps["bvh"], target_fps=FPS)
    if path.suffix.lower() == ".amc":
        return load_asf_amc(_skeleton_file(path), path, maps.get("asf", CMU_JOINT_MAP), source_fps=amc_fps,
                            target_fps=FPS)
    raise ValueError(f"{path}: not a .bvh or .amc file")


def retarget(positions: Tensor, source: str = "positions", iterations: int = 40) -> RetargetedClip:
    """Fit the 26-joint body (one size for the clip) to joint positions ``(F, 26, 3)`` (m, world, y up)."""
    if positions.shape[0] < 2:
        raise ValueError(f"{source}: a clip needs at least 2 frames, got {positions.shape[0]}")
    fit = fit_skeleton(EGOBODY3M_SKELETON, positions.double(), iterations=iterations)
    if fit.mean_error > MAX_FIT_ERROR:
        raise ValueError(f"{source}: the 26-joint body fits the file's joints only to {fit.mean_error * 100:.1f} cm "
                         f"on average (> {MAX_FIT_ERROR * 100:.0f} cm): check the joint map")
    odd = {n: round(s, 2) for n, s in zip(EGOBODY3M_SKELETON.joint_names, fit.bone_scales[0].tolist())
           if not 1.0 / MAX_BONE_SCALE <= s <= MAX_BONE_SCALE}
    if odd:
        raise ValueError(f"{source}: the bones to {list(odd)} come out {list(odd.values())} times the template's: "
                         "check the joint map and the file's units")
    return RetargetedClip(local_rotations=fit.local_rotations.float(),
                          root_rotation=fit.root_transform[:, :3, :3].float(),
                          pelvis=fit.positions[:, _ROOT].float(), bone_scales=fit.bone_scales[0].float(),
                          fit_error=fit.mean_error, source=source)


def _window(num_clip: int, num_frames: int, start: int) -> np.ndarray:
    """Frame indices of a window; a clip shorter than the window plays forwards and backwards."""
    period = max(2 * (num_clip - 1), 1)
    k = (start + np.arange(num_frames)) % period
    return np.where(k < num_clip, k, period - k)


def clip_motion(clip: RetargetedClip, subject: Subject, num_frames: int, rng: np.random.Generator) -> Motion:
    """A :class:`~epfv2_zoo.data.synthetic.motion.Motion` of ``num_frames`` replaying a random window of
    ``clip`` on ``subject``, turned by a random heading and started at a random point within 1 m of the origin."""
    start = int(rng.integers(0, max(clip.num_frames - num_frames, 0) + 1))
    idx = torch.from_numpy(_window(clip.num_frames, num_frames, start))
    scales = subject.bone_scales.to(torch.float64)
    ratio = float(scales[_LEGS].mean() / clip.bone_scales[_LEGS].double().mean())
    yaw = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    turn = torch.tensor([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], dtype=torch.float64)
    pelvis = clip.pelvis[idx].double() * ratio
    pelvis[:, [0, 2]] -= pelvis[0, [0, 2]].clone()
    pelvis = pelvis @ turn.T
    pelvis[:, [0, 2]] += torch.from_numpy(rng.uniform(-1.0, 1.0, size=2))
    root_rot = turn @ clip.root_rotation[idx].double()
    local = clip.local_rotations[idx].double()
    root_transform = torch.eye(4, dtype=torch.float64).repeat(num_frames, 1, 1)
    root_transform[:, :3, :3] = root_rot
    body = forward_kinematics(EGOBODY3M_SKELETON, local, scales, root_transform)
    joints = body.positions - body.positions[:, _ROOT:_ROOT + 1] + pelvis[:, None]
    lowest = joints[:, list(WIDE_CONTACT_JOINTS), 1].min(dim=1).values
    # A low percentile, not the minimum: one frame of a foot through the capture floor must not lift the clip.
    joints[..., 1] += foot_clearance(subject) - float(torch.quantile(lowest, 0.02))
    world_from_root = root_transform.clone()
    world_from_root[:, :3, 3] = joints[:, _ROOT] - (root_rot @ (EGOBODY3M_SKELETON.offsets_tensor(torch.float64)
                                                                [_ROOT] * scales[_ROOT]))
    world_from_head = torch.eye(4, dtype=torch.float64).repeat(num_frames, 1, 1)
    world_from_head[:, :3, :3] = body.global_rotations[:, 0]
    world_from_head[:, :3, 3] = joints[:, 0]
    f32 = torch.float32
    return Motion(joints_world=joints.to(f32), world_from_head=world_from_head.to(f32), local_rotations=local.to(f32),
                  global_rotations=body.global_rotations.to(f32), world_from_root=world_from_root.to(f32),
                  joint_angles=None, activity=torch.full((num_frames,), mocap_kind_index(), dtype=torch.long),
                  bone_scales=subject.bone_scales.clone())


class MotionLibrary:
    """The clips of a ``motion_dir``, each loaded and retargeted on first use (then kept in memory)."""

    def __init__(self, motion_dir: str | Path, amc_fps: float = CMU_FPS) -> None:
        self.files = find_motion_files(motion_dir)
        self.amc_fps = amc_fps
        self._clips: dict[int, RetargetedClip] = {}

    def __len__(self) -> int:
        return len(self.files)

    def clip(self, k: int) -> RetargetedClip:
        if k not in self._clips:
            path = self.files[k]
            self._clips[k] = retarget(load_motion_file(path, self.amc_fps), source=str(path))
        return self._clips[k]

    def motion(self, rng: np.random.Generator, subject: Subject, num_frames: int) -> Motion:
        """A window of a random clip on ``subject`` (:func:`clip_motion`)."""
        return clip_motion(self.clip(int(rng.integers(len(self.files)))), subject, num_frames, rng)


@lru_cache(maxsize=4)
def motion_library(motion_dir: str, amc_fps: float = CMU_FPS) -> MotionLibrary:
    """The process's :class:`MotionLibrary` of ``motion_dir`` (shared by every split: each file is retargeted once)."""
    return MotionLibrary(motion_dir, amc_fps)
