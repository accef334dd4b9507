"""A small reader for the Acclaim ASF/AMC motion-capture format (the CMU Graphics Lab Motion Capture Database).

Conventions (the common reading of the Acclaim spec, as used for the CMU database):

* ASF ``:units``: ``length L`` means file lengths are inches times ``L`` (CMU: ``L = 0.45``), so metres are
  ``value * 0.0254 / L``; ``angle deg`` (default) or ``rad``. The file's y axis is up, like our world.
* Each bone has a unit ``direction`` and a ``length`` in the root's rest frame, an ``axis a b c ORDER`` (its local
  frame ``C``) and the rotation ``dof`` it moves in (``rx ry rz``, any subset and order). Rotations compose about
  static axes in the order listed: ``"XYZ"`` is ``Rz @ Ry @ Rx`` (scipy's ``Rotation.from_euler("xyz")``).
* Per frame, a bone's motion ``M`` (its dof values, in the dof order) acts in its axis frame:
  ``global = parent global @ C @ M @ C^-1``; the bone's *end* is ``parent end + length * global @ direction``.
  The root's end is its position channels; its ``order`` line names the AMC root channels, its ``axis`` line
  the order its rotation channels compose in.
* AMC files hold no frame rate: the CMU database is 120 fps (:data:`CMU_FPS`).

A point of the 26-joint body is a bone's end (``"lfemur"``: the knee) or a point along a bone from its start
(``"lfoot@0.5"``: halfway from the ankle to the ball of the foot), see :data:`CMU_JOINT_MAP`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from epfv2_zoo.body import EGOBODY3M_SKELETON
from epfv2_zoo.data.synthetic.bvh import resample
from epfv2_zoo.data.synthetic.motion import axis_rotation

Tensor = torch.Tensor

#: Frame rate of AMC files from the CMU database.
CMU_FPS = 120.0
#: Metres per inch: ASF ``length L`` units are ``inch * L``.
_INCH = 0.0254
_AXES = {"X": 0, "Y": 1, "Z": 2}

#: Where each EgoBody3M joint sits on the CMU skeleton (bone end, or ``bone@fraction`` from the bone's start).
CMU_JOINT_MAP: dict[str, str] = {
    "b_spine0": "root", "b_spine1": "lowerback", "b_spine2": "upperback", "b_spine3": "thorax",
    "b_neck0": "lowerneck", "b_head": "upperneck",
    **{f"b_{s}_{ours}": f"{s}{cmu}" for s in ("l", "r") for ours, cmu in (
        ("shoulder", "clavicle@0.15"), ("arm", "clavicle"), ("forearm", "humerus"), ("wrist", "radius"),
        ("upleg", "hipjoint"), ("leg", "femur"), ("foot_twist", "tibia"), ("talocrural", "tibia"),
        ("subtalar", "foot@0.15"), ("transversetarsal", "foot@0.5"))},
}


@dataclass
class ASFBone:
    """One ASF bone: unit ``direction`` (rest, root frame), ``length`` (file units), axis frame ``C``, dof names."""

    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    dof: list[str] = field(default_factory=list)
    parent: str | None = None
    axis_order: str = "XYZ"


@dataclass
class ASFSkeleton:
    """A parsed ASF file: bones by name (``"root"`` included, parents before children in ``order``)."""

    bones: dict[str, ASFBone]
    order: list[str]
    root_channels: list[str]
    length_unit: float
    degrees: bool

    @property
    def metres_per_unit(self) -> float:
        return _INCH / self.length_unit


def _euler(order: str, angles: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` about static axes in ``order`` (e.g. ``"XYZ"``) by ``angles (..., len(order))`` deg."""
    rot = np.broadcast_to(np.eye(3), (*angles.shape[:-1], 3, 3)).copy()
    for k, axis in enumerate(order.upper()):
        rot = axis_rotation(_AXES[axis], angles[..., k]) @ rot
    return rot


def _sections(text: str, source: str) -> dict[str, list[list[str]]]:
    """``{":keyword": [line tokens, ...]}`` of an ASF file (comments dropped)."""
    out: dict[str, list[list[str]]] = {}
    current = None
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith(":"):
            head, *rest = line.split(None, 1)
            current = head.lower()
            out[current] = [rest[0].split()] if rest else []
        elif current is None:
            raise ValueError(f"{source}: text before the first ':keyword' section: {line!r}")
        else:
            out[current].append(line.split())
    return out


def _floats(tokens: list[str], count: int, what: str, source: str) -> np.ndarray:
    try:
        values = np.asarray([float(t) for t in tokens[:count]], dtype=np.float64)
    except ValueError:
        values = np.empty(0)
    if values.shape != (count,):
        raise ValueError(f"{source}: {what} needs {count} numbers, got {tokens}")
    return values


def parse_asf(text: str, source: str = "asf") -> ASFSkeleton:
    """Parse ASF text (``ValueError`` naming ``source`` and the problem on malformed input)."""
    sec = _sections(text, source)
    for needed in (":root", ":bonedata", ":hierarchy"):
        if needed not in sec:
            raise ValueError(f"{source}: missing the {needed} section")
    units = {t[0].lower(): t[1] for t in sec.get(":units", []) if len(t) >= 2}
    length_unit = float(units.get("length", 1.0))
    degrees = units.get("angle", "deg").lower().startswith("deg")
    root = {t[0].lower(): t[1:] for t in sec[":root"] if t}
    root_channels = [c.upper() for c in root.get("order", [])]
    bad = [c for c in root_channels if c not in ("TX", "TY", "TZ", "RX", "RY", "RZ")]
    if bad or not root_channels:
        raise ValueError(f"{source}: root 'order' must list TX TY TZ RX RY RZ channels, got {root_channels}")
    root_axis = root.get("axis", ["XYZ"])[0].upper()
    # The root's "axis" line is its rotation order; its frame C is the identity.
    bones = {"root": ASFBone("root", np.zeros(3), 0.0, np.zeros(3), [], None, root_axis)}
    current: dict | None = None
    for tokens in sec[":bonedata"]:
        key = tokens[0].lower()
        if key == "begin":
            current = {}
        elif key == "end":
            if current is None or "name" not in current:
                raise ValueError(f"{source}: a bonedata block without a name")
            name = current["name"]
            direction = current.get("direction", np.array([0.0, 1.0, 0.0]))
            norm = float(np.linalg.norm(direction))
            bone = ASFBone(name, direction / norm if norm > 0 else direction, current.get("length", 0.0),
                           current.get("axis", np.zeros(3)), current.get("dof", []),
                           axis_order=current.get("axis_order", "XYZ"))
            bones[name] = bone
            current = None
        elif current is None:
            raise ValueError(f"{source}: bonedata line outside begin/end: {tokens}")
        elif key == "name":
            current["name"] = tokens[1]
        elif key == "direction":
            current["direction"] = _floats(tokens[1:], 3, "direction", source)
        elif key == "length":
            current["length"] = float(_floats(tokens[1:], 1, "length", source)[0])
        elif key == "axis":
            current["axis"] = _floats(tokens[1:], 3, "axis", source)
            current["axis_order"] = tokens[4].upper() if len(tokens) > 4 else "XYZ"
        elif key == "dof":
            dof = [d.lower() for d in tokens[1:]]
            if any(d not in ("rx", "ry", "rz") for d in dof):
                raise ValueError(f"{source}: bone {current.get('name')!r} has unsupported dof {dof} "
                                 "(only rotations rx ry rz)")
            current["dof"] = dof
    for tokens in sec[":hierarchy"]:
        if tokens[0].lower() in ("begin", "end"):
            continue
        parent, children = tokens[0], tokens[1:]
        if parent not in bones:
            raise ValueError(f"{source}: hierarchy names unknown bone {parent!r}")
        for child in children:
            if child not in bones:
                raise ValueError(f"{source}: hierarchy names unknown bone {child!r}")
            bones[child].parent = parent
    orphans = [n for n in bones if n != "root" and bones[n].parent is None]
    if orphans:
        raise ValueError(f"{source}: bones {orphans} are not in the hierarchy")
    return ASFSkeleton(bones=bones, order=_topological(bones, source), root_channels=root_channels,
                       length_unit=length_unit, degrees=degrees)


def _topological(bones: dict[str, ASFBone], source: str) -> list[str]:
    """Bone names, parents before children (bonedata order otherwise)."""
    order, pending = ["root"], [n for n in bones if n != "root"]
    while pending:
        ready = [n for n in pending if bones[n].parent in order]
        if not ready:
            raise ValueError(f"{source}: bones {pending} do not hang from the root (a cycle in the hierarchy)")
        order += ready
        pending = [n for n in pending if n not in ready]
    return order


def parse_amc(text: str, skeleton: ASFSkeleton, source: str = "amc") -> dict[str, np.ndarray]:
    """Per-bone channel values ``{bone: (F, channels)}`` of an AMC file (missing entries are 0)."""
    frames: list[dict[str, list[float]]] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or line.startswith(":"):
            continue
        tokens = line.split()
        if len(tokens) == 1 and tokens[0].isdigit():
            frames.append({})
            continue
        if not frames:
            raise ValueError(f"{source}: values before the first frame number: {line!r}")
        name = tokens[0]
        if name not in skeleton.bones:
            raise ValueError(f"{source}: frame {len(frames)} names bone {name!r} that the ASF lacks")
        try:
            frames[-1][name] = [float(v) for v in tokens[1:]]
        except ValueError:
            raise ValueError(f"{source}: frame {len(frames)}: non-numeric values for {name!r}") from None
    if not frames:
        raise ValueError(f"{source}: no frames")
    out = {}
    for name in skeleton.order:
        width = len(skeleton.root_channels) if name == "root" else len(skeleton.bones[name].dof)
        values = np.zeros((len(frames), width))
        for f, frame in enumerate(frames):
            if name in frame:
                if len(frame[name]) != width:
                    raise ValueError(f"{source}: frame {f + 1}: {name!r} has {len(frame[name])} values, "
                                     f"expected {width}")
                values[f] = frame[name]
        out[name] = values
    return out


def asf_amc_positions(skeleton: ASFSkeleton, motion: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{bone: (start (F, 3), end (F, 3))}`` in file units (module docstring conventions)."""
    to_deg = 1.0 if skeleton.degrees else 180.0 / math.pi
    root_values = motion["root"]
    f = root_values.shape[0]
    trans = np.zeros((f, 3))
    angles = np.zeros((f, 3))  # by axis x, y, z; composed in the root's axis order
    for k, ch in enumerate(skeleton.root_channels):
        if ch.startswith("T"):
            trans[:, _AXES[ch[1]]] = root_values[:, k]
        else:
            angles[:, _AXES[ch[1]]] = root_values[:, k] * to_deg
    order = skeleton.bones["root"].axis_order
    glob = {"root": _euler(order, angles[:, [_AXES[a] for a in order]])}
    ends = {"root": trans}
    out = {"root": (trans, trans)}
    for name in skeleton.order[1:]:
        bone = skeleton.bones[name]
        c = _euler(bone.axis_order, bone.axis[None] * to_deg)[0]
        values = motion[name] * to_deg
        order = "".join(d[1].upper() for d in bone.dof)
        m = _euler(order, values) if order else np.eye(3)
        glob[name] = glob[bone.parent] @ c @ m @ c.T
        start = ends[bone.parent]
        ends[name] = start + bone.length * np.einsum("fij,j->fi", glob[name], bone.direction)
        out[name] = (start, ends[name])
    return out


def _point(segments: dict[str, tuple[np.ndarray, np.ndarray]], spec: str, source: str) -> np.ndarray:
    name, _, frac = spec.partition("@")
    if name not in segments:
        raise ValueError(f"{source}: the joint map names bone {name!r} that the ASF lacks; it has {sorted(segments)}")
    start, end = segments[name]
    if not frac:
        return end
    t = float(frac)
    return (1.0 - t) * start + t * end


def load_asf_amc(asf: str | Path, amc: str | Path, joint_map: dict[str, str] | None = None,
                 source_fps: float = CMU_FPS, target_fps: float | None = 30.0) -> Tensor:
    """EgoBody3M joint positions ``(T, 26, 3)`` (metres, y-up world) from an ASF skeleton and an AMC motion.

    Args:
        asf, amc: the two files.
        joint_map: for every EgoBody3M joint name, a bone's end or ``"bone@fraction"``; default
            :data:`CMU_JOINT_MAP` (the CMU database's bone names).
        source_fps: the AMC's frame rate (files do not store it; CMU: 120).
        target_fps: resample linearly to this rate (``None`` keeps the file's frames).
    """
    joint_map = CMU_JOINT_MAP if joint_map is None else joint_map
    ours = EGOBODY3M_SKELETON.joint_names
    missing = [n for n in ours if n not in joint_map]
    unknown = [n for n in joint_map if n not in ours]
    if missing or unknown:
        raise ValueError(f"joint_map must map every EgoBody3M joint; missing {missing}, unknown {unknown}")
    if source_fps <= 0:
        raise ValueError(f"source_fps must be > 0, got {source_fps}")
    skeleton = parse_asf(Path(asf).read_text(), source=str(asf))
    motion = parse_amc(Path(amc).read_text(), skeleton, source=str(amc))
    segments = asf_amc_positions(skeleton, motion)
    pos = np.stack([_point(segments, joint_map[n], str(asf)) for n in ours], axis=1) * skeleton.metres_per_unit
    if target_fps is not None and abs(source_fps - target_fps) > 1e-6:
        pos = resample(pos, source_fps, target_fps)
    return torch.tensor(pos, dtype=torch.float32)
