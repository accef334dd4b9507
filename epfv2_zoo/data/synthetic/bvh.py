"""A small BVH reader: HIERARCHY (ROOT / JOINT / End Site, OFFSET, CHANNELS) and MOTION, Euler channels.

Conventions (the common BVH reading): a joint's local transform is ``T(offset + position channels) @
R_1 @ R_2 @ R_3`` where ``R_i`` are rotations about the axes of its rotation channels *in the order
listed* (intrinsic), in degrees; global = parent global @ local. ``End Site`` points are named
``"<parent name>/End"``. The BVH's up axis is taken as the world's (y-up, like EgoBody3M); units are
converted with ``scale`` (BVH files are usually in centimetres: ``scale = 0.01``). The floor is not
moved: joints keep the file's heights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from epfv2_zoo.body import EGOBODY3M_SKELETON
from epfv2_zoo.data.synthetic.motion import axis_rotation

Tensor = torch.Tensor

_AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclass
class BVHJoint:
    """One BVH node: ``parent`` index (-1 for the root), ``offset`` (file units), channel names."""

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: list[str] = field(default_factory=list)


@dataclass
class BVHClip:
    """A parsed BVH file: ``joints`` (parents first), ``frame_time`` (s) and ``motion (F, total channels)``."""

    joints: list[BVHJoint]
    frame_time: float
    motion: np.ndarray

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]


def parse_bvh(text: str, source: str = "bvh") -> BVHClip:
    """Parse BVH text (``ValueError`` naming ``source`` and the problem on malformed input)."""
    tokens = text.split()
    pos = 0

    def take() -> str:
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError(f"{source}: unexpected end of file")
        pos += 1
        return tokens[pos - 1]

    def expect(word: str) -> None:
        got = take()
        if got.upper() != word.upper():
            raise ValueError(f"{source}: expected {word!r}, got {got!r}")

    expect("HIERARCHY")
    joints: list[BVHJoint] = []
    stack: list[int] = []
    kind = take()
    if kind.upper() != "ROOT":
        raise ValueError(f"{source}: the hierarchy must start with ROOT, got {kind!r}")
    while True:
        if kind.upper() in ("ROOT", "JOINT"):
            name = take()
        elif kind.upper() == "END":
            expect("Site")
            name = f"{joints[stack[-1]].name}/End"
        else:
            raise ValueError(f"{source}: expected ROOT, JOINT or End Site, got {kind!r}")
        expect("{")
        expect("OFFSET")
        try:
            offset = (float(take()), float(take()), float(take()))
        except ValueError:
            raise ValueError(f"{source}: OFFSET of {name!r} needs three numbers") from None
        joint = BVHJoint(name, stack[-1] if stack else -1, offset)
        if kind.upper() != "END":
            expect("CHANNELS")
            count = int(take())
            joint.channels = [take() for _ in range(count)]
            bad = [c for c in joint.channels if len(c) != 9 or c[0].upper() not in _AXES
                   or c[1:].lower() not in ("position", "rotation")]
            if bad:
                raise ValueError(f"{source}: joint {name!r} has unknown channels {bad}")
        joints.append(joint)
        stack.append(len(joints) - 1)
        # Close finished blocks, then read the next node or leave the hierarchy.
        while True:
            word = take()
            if word == "}":
                stack.pop()
                if not stack:
                    break
                continue
            kind = word
            break
        if not stack:
            break
    expect("MOTION")
    expect("Frames:")
    frames = int(take())
    expect("Frame")
    expect("Time:")
    frame_time = float(take())
    n_ch = sum(len(j.channels) for j in joints)
    values = tokens[pos:]
    if len(values) != frames * n_ch:
        raise ValueError(f"{source}: MOTION has {len(values)} numbers, expected {frames} frames x {n_ch} channels")
    motion = np.asarray(values, dtype=np.float64).reshape(frames, n_ch)
    return BVHClip(joints=joints, frame_time=frame_time, motion=motion)


def bvh_positions(clip: BVHClip) -> np.ndarray:
    """Global positions ``(F, N, 3)`` (file units) of every node of ``clip``, in ``clip.names`` order."""
    f = clip.motion.shape[0]
    n = len(clip.joints)
    rot = np.zeros((f, n, 3, 3))
    pos = np.zeros((f, n, 3))
    col = 0
    for k, joint in enumerate(clip.joints):
        local_r = np.tile(np.eye(3), (f, 1, 1))
        local_t = np.tile(np.asarray(joint.offset), (f, 1))
        for ch in joint.channels:
            axis, what = _AXES[ch[0].upper()], ch[1:].lower()
            if what == "position":
                local_t[:, axis] += clip.motion[:, col]
            else:
                local_r = local_r @ axis_rotation(axis, clip.motion[:, col])
            col += 1
        if joint.parent < 0:
            rot[:, k], pos[:, k] = local_r, local_t
        else:
            p = joint.parent
            rot[:, k] = rot[:, p] @ local_r
            pos[:, k] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], local_t)
    return pos


def resample(x: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Linear resampling of ``(F, ...)`` from ``src_fps`` to ``dst_fps`` over the same duration."""
    f = x.shape[0]
    duration = (f - 1) / src_fps
    n = int(math.floor(duration * dst_fps + 1e-9)) + 1
    t = np.arange(n) / dst_fps * src_fps
    i0 = np.clip(np.floor(t).astype(int), 0, f - 1)
    i1 = np.clip(i0 + 1, 0, f - 1)
    w = (t - i0).reshape(-1, *([1] * (x.ndim - 1)))
    return (1 - w) * x[i0] + w * x[i1]


def load_bvh(path: str | Path, joint_map: dict[str, str], scale: float = 0.01,
             target_fps: float | None = 30.0) -> Tensor:
    """EgoBody3M joints ``(T, 26, 3)`` (metres, the file's axes taken as the y-up world) from a BVH file.

    Args:
        path: the ``.bvh`` file.
        joint_map: for *every* EgoBody3M joint name, the BVH node that stands for it (a ``JOINT`` name or
            ``"<joint>/End"`` for an end site; several of ours may share one node, e.g. both ankle joints).
        scale: metres per BVH unit (0.01 for centimetres).
        target_fps: resample linearly to this frame rate (``None`` keeps the file's frames).
    """
    path = Path(path)
    clip = parse_bvh(path.read_text(), source=str(path))
    ours = EGOBODY3M_SKELETON.joint_names
    missing = [n for n in ours if n not in joint_map]
    unknown = [n for n in joint_map if n not in ours]
    if missing or unknown:
        raise ValueError(f"joint_map must map every EgoBody3M joint; missing {missing}, unknown {unknown}")
    names = clip.names
    absent = sorted({v for v in joint_map.values() if v not in names})
    if absent:
        raise ValueError(f"{path}: joint_map names BVH nodes {absent} that the file lacks; it has {names}")
    pos = bvh_positions(clip)[:, [names.index(joint_map[n]) for n in ours]] * scale
    if target_fps is not None and clip.frame_time > 0 and abs(1.0 / clip.frame_time - target_fps) > 1e-6:
        pos = resample(pos, 1.0 / clip.frame_time, target_fps)
    return torch.tensor(pos, dtype=torch.float32)
