"""Procedural full-body motion at 30 fps: joint-angle trajectories through forward kinematics.

Conventions:

* World: y-up, metres, floor at ``y = 0``. Body frame (the skeleton's rest frame): x = left, y = up,
  z = forward. Joint frames at rest are parallel to the body frame (see :mod:`epfv2_zoo.body.skeleton`),
  so the head joint's global frame is the *head frame* (x left, y up, z forward).
* A motion is a sequence of *activity segments* (:data:`ACTIVITIES`, the classic default, or any of
  :data:`ALL_KINDS` with :mod:`epfv2_zoo.data.synthetic.motion_kinds`' wider repertoire), each a function of time giving
  anatomical angles (:data:`ANGLE_NAMES`, degrees, left/right limbs mirror-symmetric). Consecutive
  segments cross-fade with smoothstep weights that sum to one. Angles are then compensated (hip flexion
  is written relative to the vertical, so pelvis tilt is added back), clamped to :data:`ANGLE_LIMITS`
  (per joint) and turned into local rotations (:func:`local_rotations_from_angles`).
* Root motion is not scripted: the heading integrates a per-segment turn rate, the horizontal position
  follows from keeping the lowest foot contact point still ("foot lock", so walking speed comes from
  the leg swing and crouching moves the pelvis back), and the height puts the lowest foot point one foot
  radius above the floor (a soft minimum, so the root height stays smooth when the supporting foot changes).

Everything is a deterministic function of the seed (``numpy.random.default_rng``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d

from epfv2_zoo.body import EGOBODY3M_SKELETON, forward_kinematics
import epfv2_zoo.data.synthetic.motion_kinds as motion_kinds
from epfv2_zoo.data.synthetic.activities import ACTIVITIES, ACTIVITY_WEIGHTS, MIN_SECONDS, SEGMENTS
from epfv2_zoo.data.synthetic.motion_layers import STANDING_KINDS, LayerConfig, add_limb_layers
from epfv2_zoo.data.synthetic.poses import ANGLE_LIMITS, ANGLE_NAMES, IDX, SIDE_ANGLES, ramp
from epfv2_zoo.data.synthetic.subject import PRIMITIVES, Subject, sample_subject

Tensor = torch.Tensor

FPS = 30.0
_LOW = np.array([ANGLE_LIMITS[n][0] for n in ANGLE_NAMES], dtype=np.float64)
_HIGH = np.array([ANGLE_LIMITS[n][1] for n in ANGLE_NAMES], dtype=np.float64)

#: Foot contact points (heels and midfeet) used for foot lock and floor contact.
CONTACT_JOINTS = (18, 19, 24, 25)
_FOOT_LOCK_TEMPERATURE = 0.01   # m: soft weighting of the contact points by height
_FOOT_LOCK_SPEED = 0.01        # m/frame: ... and by horizontal speed relative to the body
_FLOOR_TEMPERATURE = 0.004      # m: soft minimum of contact heights
_ROOT_SMOOTHING = 2.0           # frames: Gaussian sigma on the root translation
_BLEND_FRAMES = 14
_CLAMP_SOFTNESS = 2.5           # degrees


@dataclass
class Motion:
    """A generated motion (T frames at :data:`FPS`), all in the world frame (y-up, m).

    Attributes:
        joints_world: ``(T, 26, 3)`` joint positions.
        world_from_head: ``(T, 4, 4)`` head frame (x left, y up, z forward) at the base of the skull.
        local_rotations: ``(T, 26, 3, 3)`` local joint rotations (FK convention of :mod:`epfv2_zoo.body.fk`).
        global_rotations: ``(T, 26, 3, 3)`` joint orientations in the world.
        world_from_root: ``(T, 4, 4)`` the FK ``root_transform`` (heading about y and translation).
        joint_angles: ``(T, len(ANGLE_NAMES))`` the clamped local anatomical angles (degrees); ``None`` for
            motion from files (:mod:`~epfv2_zoo.data.synthetic.mocap`).
        activity: ``(T,)`` long, index into :func:`all_kinds` of the dominant segment per frame
            (:func:`mocap_kind_index` for motion from files).
        bone_scales: ``(26,)`` the subject's bone scales.
        fps: frames per second.
    """

    joints_world: Tensor
    world_from_head: Tensor
    local_rotations: Tensor
    global_rotations: Tensor
    world_from_root: Tensor
    joint_angles: Tensor | None
    activity: Tensor
    bone_scales: Tensor
    fps: float = FPS

    @property
    def num_frames(self) -> int:
        return self.joints_world.shape[0]

    @property
    def activity_names(self) -> list[str]:
        """Per-frame activity names (:data:`MOCAP_KIND` for motion from files)."""
        names = (*all_kinds(), MOCAP_KIND)
        return [names[i] for i in self.activity.tolist()]




# ----------------------------------------------------------------------------------- angles -> rotations
def axis_rotation(axis: int, deg: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` about axis 0 = x, 1 = y, 2 = z by ``deg (...)`` degrees
    (right-handed, acting on column vectors)."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r[..., axis, axis] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., i, j] = -s
    r[..., j, i] = s
    return r


_MIRROR = np.diag([-1.0, 1.0, 1.0])
_JOINTS = {"l": (1, 2, 3, 4, 20, 21, 22), "r": (5, 6, 7, 8, 14, 15, 16)}


def soft_clamp(x: np.ndarray, low: np.ndarray, high: np.ndarray, softness: float) -> np.ndarray:
    """Smooth clamp into the open interval ``(low, high)``: ``x`` itself well inside (error below
    ``softness * exp(-distance / softness)``), approaching the limit smoothly outside."""
    def softplus(z: np.ndarray) -> np.ndarray:
        return np.logaddexp(0.0, z / softness) * softness

    return low + softplus(x - low) - softplus(x - high)


def local_angles(angles: np.ndarray) -> np.ndarray:
    """Compensate and clamp anatomical angles ``(T, P)`` (degrees) into local joint angles.

    Hip flexion and ankle are authored relative to the vertical / a flat foot; the pelvis pitch is added
    to hip flexion (legs stay vertical when the pelvis tilts) and the ankle gets ``hip - knee`` (foot flat).
    Then every angle is clamped to :data:`ANGLE_LIMITS` with a smooth (softplus) clamp: a hard clip
    would put velocity kinks (acceleration spikes) wherever a curve touches a limit.
    """
    out = angles.copy()
    for s in ("l", "r"):
        hip, knee = out[:, IDX[f"{s}_hip_flex"]], out[:, IDX[f"{s}_knee"]]
        out[:, IDX[f"{s}_ankle"]] += hip - knee
        out[:, IDX[f"{s}_hip_flex"]] = hip + out[:, IDX["pelvis_pitch"]]
    return soft_clamp(out, _LOW, _HIGH, _CLAMP_SOFTNESS)


def local_rotations_from_angles(angles: np.ndarray) -> np.ndarray:
    """Local joint rotations ``(T, 26, 3, 3)`` from clamped local angles ``(T, P)`` (degrees).

    Left limbs are built in the body axes; right limbs are their mirror images ``M R M`` with
    ``M = diag(-1, 1, 1)``.
    """
    t = angles.shape[0]
    ax = axis_rotation
    g = {n: angles[:, i] for i, n in enumerate(ANGLE_NAMES)}
    rots = np.tile(np.eye(3), (t, EGOBODY3M_SKELETON.num_joints, 1, 1))
    rots[:, 10] = ax(1, g["pelvis_yaw"]) @ ax(0, g["pelvis_pitch"]) @ ax(2, g["pelvis_roll"])
    spine = ax(1, g["spine_twist"] / 3) @ ax(0, g["spine_flex"] / 3) @ ax(2, -g["spine_bend"] / 3)
    rots[:, 11] = rots[:, 12] = rots[:, 13] = spine
    rots[:, 9] = ax(1, g["neck_yaw"]) @ ax(0, g["neck_pitch"])
    rots[:, 0] = ax(1, g["head_yaw"]) @ ax(0, g["head_pitch"]) @ ax(2, g["head_roll"])
    for s, (clav, arm, elbow, wrist, hip, knee, ankle) in _JOINTS.items():
        a = {n: g[f"{s}_{n}"] for n in SIDE_ANGLES}
        side = {
            clav: ax(2, a["clav_elev"]),
            arm: ax(1, -a["sh_horiz"]) @ ax(0, -a["sh_flex"]) @ ax(2, a["sh_abd"] - 90.0)
            @ ax(0, a["sh_twist"]),
            elbow: ax(1, -a["elbow"]),
            wrist: ax(1, -a["wrist"]),
            hip: ax(1, a["hip_rot"]) @ ax(0, -a["hip_flex"]) @ ax(2, a["hip_abd"]),
            knee: ax(0, a["knee"]),
            ankle: ax(0, a["ankle"]),
        }
        for j, r in side.items():
            rots[:, j] = _MIRROR @ r @ _MIRROR if s == "r" else r
    return rots


# ----------------------------------------------------------------------------------- root motion
def _yaw_matrices(heading: np.ndarray) -> np.ndarray:
    return axis_rotation(1, np.degrees(heading))


def _soft_min(h: np.ndarray, temperature: float) -> np.ndarray:
    """Smooth lower bound of ``min(h, axis=-1)`` (within ``temperature * log(n)``)."""
    m = h.min(axis=-1, keepdims=True)
    return m[..., 0] - temperature * np.log(np.exp(-(h - m) / temperature).sum(-1))


def _root_translation(body_contacts: np.ndarray, heading: np.ndarray, start_xz: np.ndarray,
                      clearance: float) -> np.ndarray:
    """World translation ``(T, 3)`` of the root transform from body-frame contact points ``(T, C, 3)``.

    Horizontal: the soft-lowest and slowest contact point stays still between frames. Vertical: the soft-lowest
    contact point sits ``clearance`` above the floor.
    """
    rot = _yaw_matrices(heading)  # (T, 3, 3)
    world = np.einsum("tij,tcj->tci", rot, body_contacts)  # rotated, before translation
    h = body_contacts[..., 1]
    t = np.zeros((len(heading), 3))
    t[:, 1] = clearance - _soft_min(h, _FLOOR_TEMPERATURE)
    hm = 0.5 * (h[:-1] + h[1:])
    move = world[:-1] - world[1:]
    speed = np.linalg.norm(move[..., [0, 2]], axis=-1)
    # A supporting foot is low *and* slow: a swinging foot that passes low (a kick) is not planted.
    score = (hm - hm.min(-1, keepdims=True)) / _FOOT_LOCK_TEMPERATURE \
        + (speed - speed.min(-1, keepdims=True)) / _FOOT_LOCK_SPEED
    w = np.exp(-score)
    w /= w.sum(-1, keepdims=True)
    step = np.einsum("tc,tci->ti", w, move)
    t[0, [0, 2]] = start_xz
    t[1:, 0] = start_xz[0] + np.cumsum(step[:, 0])
    t[1:, 2] = start_xz[1] + np.cumsum(step[:, 2])
    # Support changes (heel strike) are velocity kinks; a light low-pass keeps accelerations plausible
    # at the price of millimetres of foot slip.
    return gaussian_filter1d(t, _ROOT_SMOOTHING, axis=0, mode="nearest")


# ----------------------------------------------------------------------------------- public API
#: The activity name of motion from files.
MOCAP_KIND = "mocap"


def mocap_kind_index() -> int:
    """The :attr:`Motion.activity` index of motion from files (after every procedural kind)."""
    return len(all_kinds())


def all_kinds() -> tuple[str, ...]:
    """Every motion kind: the classic :data:`ACTIVITIES`, then the wider repertoire's (their activity indices)."""
    return ACTIVITIES + motion_kinds.WIDE_KINDS


def _catalogue() -> tuple[tuple[str, ...], tuple[float, ...], dict, dict]:
    """(names, draw weights, segment functions, minimum seconds) of every kind."""
    return (ACTIVITIES + motion_kinds.WIDE_KINDS, ACTIVITY_WEIGHTS + motion_kinds.WIDE_WEIGHTS,
            {**SEGMENTS, **motion_kinds.WIDE_SEGMENTS}, {**MIN_SECONDS, **motion_kinds.WIDE_MIN_SECONDS})


def _schedule(rng: np.random.Generator, num_frames: int,
              activities: Sequence[str] | None = None) -> list[tuple[str, int, int]]:
    """Segments ``(activity, start frame, length)`` covering ``num_frames``, drawn from ``activities``
    (default: the classic :data:`ACTIVITIES`) with their draw weights."""
    known, all_weights, _, min_seconds = _catalogue()
    names = tuple(activities) if activities is not None else ACTIVITIES
    unknown = [a for a in names if a not in known]
    if unknown or not names:
        raise ValueError(f"activities must be a non-empty subset of {known}, got {list(names)}")
    weights = np.array([all_weights[known.index(a)] for a in names])
    out, start = [], 0
    while start < num_frames:
        name = names[rng.choice(len(names), p=weights / weights.sum())]
        seconds = max(rng.uniform(2.0, 5.0), min_seconds.get(name, 0.0))
        length = int(round(seconds * FPS))
        out.append((name, start, length))
        start += length
    return out


#: Whole-body curves a segment may add (:mod:`epfv2_zoo.data.synthetic.motion_kinds`): m, degrees, degrees.
EXTRAS = ("lift", "pitch", "roll")


def blend_segments(rng: np.random.Generator, num_frames: int, activities: Sequence[str] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Cross-faded anatomical angles ``(T, P)`` (degrees), turn rate ``(T,)`` (rad/frame), the dominant activity
    index ``(T,)`` (into :func:`all_kinds`) and the cross-faded whole-body curves ``{lift, pitch, roll}`` ``(T,)``
    for a random segment schedule over ``activities`` (default: the classic ones)."""
    known, _, segments, _ = _catalogue()
    schedule = _schedule(rng, num_frames, activities)
    frames = np.arange(num_frames, dtype=np.float64)
    half = _BLEND_FRAMES / 2.0
    total = np.zeros((num_frames, len(ANGLE_NAMES)))
    rate = np.zeros(num_frames)
    extras = {k: np.zeros(num_frames) for k in EXTRAS}
    weights = []
    for k, (name, start, length) in enumerate(schedule):
        rise = ramp((frames - (start - half)) / _BLEND_FRAMES) if k > 0 else np.ones(num_frames)
        fall = 1.0 - ramp((frames - (start + length - half)) / _BLEND_FRAMES) if k < len(schedule) - 1 \
            else np.ones(num_frames)
        w = rise * fall
        tau = (frames - start) / FPS
        angles, turn, *more = segments[name](rng, tau, length / FPS)
        total += w[:, None] * angles
        rate += w * turn / FPS
        for key, curve in (more[0] if more else {}).items():
            extras[key] += w * curve
        weights.append(w)
    w_all = np.stack(weights)  # (K, T); sums to one by construction
    names = [known.index(n) for n, _, _ in schedule]
    activity = np.array(names)[w_all.argmax(0)]
    norm = w_all.sum(0)
    return total / norm[:, None], rate / norm, activity, {k: v / norm for k, v in extras.items()}


def _tilt(body_positions: Tensor, body_rotations: Tensor, pitch: np.ndarray, roll: np.ndarray
          ) -> tuple[Tensor, Tensor, Tensor]:
    """The body turned about its pelvis by ``R_x(pitch) @ R_y(roll)`` (degrees, body frame): lying and crawling.

    Returns the turned positions and rotations, and the turn as a ``(T, 4, 4)`` transform of the body frame
    (to compose into the FK root transform)."""
    rot = torch.from_numpy(axis_rotation(0, pitch) @ axis_rotation(1, roll)).to(body_positions)  # (T, 3, 3)
    pivot = body_positions[:, EGOBODY3M_SKELETON.root]
    turn = torch.eye(4, dtype=body_positions.dtype).repeat(len(rot), 1, 1)
    turn[:, :3, :3] = rot
    turn[:, :3, 3] = pivot - (rot @ pivot.unsqueeze(-1)).squeeze(-1)
    positions = (rot[:, None] @ body_positions.unsqueeze(-1)).squeeze(-1) + turn[:, None, :3, 3]
    return positions, rot[:, None] @ body_rotations, turn


def foot_clearance(subject: Subject) -> float:
    """Height (m) of the lowest foot joint above the floor: the thinnest foot capsule's radius."""
    feet = [k for k, p in enumerate(PRIMITIVES) if p.part == "feet"]
    return float(subject.radii[feet].min())


def generate_motion(seed: int, num_frames: int = 180, subject: Subject | None = None,
                    activities: Sequence[str] | None = None, layers: LayerConfig | None = None) -> Motion:
    """A procedural full-body motion, deterministic from ``seed``.

    Args:
        seed: the random seed (segment schedule, angle curves, start position and heading).
        num_frames: T, at :data:`FPS` (30).
        subject: the body (bone scales, foot radius); ``None`` = ``sample_subject(seed)``.
        activities: the kinds to draw segments from: any of :func:`all_kinds` (default: the classic
            :data:`ACTIVITIES`, the motions the bundled weights were trained on). A set with any wider kind also
            turns on the whole-body tilt and the wider floor contacts (module :mod:`motion_kinds`).
        layers: limb layers (:mod:`~epfv2_zoo.data.synthetic.motion_layers`: arm and leg motion the head does not
            announce) blended over the activities; ``None`` = none (the motion the bundled weights were trained on).

    Returns:
        :class:`Motion` in the world frame (y-up, metres, floor ``y = 0``).
    """
    if num_frames < 2:
        raise ValueError(f"num_frames must be >= 2, got {num_frames}")
    subject = subject if subject is not None else sample_subject(seed)
    rng = np.random.default_rng([int(seed), 7])
    angles, rate, activity, extras = blend_segments(rng, num_frames, activities)
    if layers is not None:
        standing = np.isin(activity, [all_kinds().index(k) for k in STANDING_KINDS])
        # a generator of its own: the heading, start and everything else drawn after stay those of the same seed
        angles = add_limb_layers(np.random.default_rng([int(seed), 7, 1]), angles, IDX, standing, FPS, layers)
    angles = local_angles(angles)
    local = torch.from_numpy(local_rotations_from_angles(angles))
    scales = subject.bone_scales.to(torch.float64)
    body = forward_kinematics(EGOBODY3M_SKELETON, local, scales)
    body_positions, body_rotations = body.positions, body.global_rotations
    wide = activities is not None and any(a not in ACTIVITIES for a in activities)
    if wide:  # the wider repertoire: whole-body tilt, and the body resting on whatever touches the floor
        body_positions, body_rotations, turn = _tilt(body_positions, body_rotations, extras["pitch"], extras["roll"])
        contact_joints = motion_kinds.WIDE_CONTACT_JOINTS
    else:
        contact_joints = CONTACT_JOINTS
    heading = rng.uniform(-np.pi, np.pi) + np.concatenate([[0.0], np.cumsum(rate[:-1])])
    clearance = foot_clearance(subject)
    contacts = body_positions[:, list(contact_joints)].numpy()
    trans = _root_translation(contacts, heading, rng.uniform(-1.0, 1.0, size=2), clearance)
    if wide:  # the smoothing of fast contact changes (running, jumping) must not sink a contact into the floor
        trans[:, 1] = np.maximum(trans[:, 1], clearance - contacts[..., 1].min(-1))
    trans[:, 1] += extras["lift"]
    world_from_root = torch.zeros(num_frames, 4, 4, dtype=torch.float64)
    world_from_root[:, :3, :3] = torch.from_numpy(_yaw_matrices(heading))
    world_from_root[:, :3, 3] = torch.from_numpy(trans)
    world_from_root[:, 3, 3] = 1.0
    rot = world_from_root[:, None, :3, :3]
    joints = (rot @ body_positions.unsqueeze(-1)).squeeze(-1) + world_from_root[:, None, :3, 3]
    if wide:  # the FK root transform includes the tilt: FK(local_rotations, scales, world_from_root) = joints
        world_from_root = world_from_root @ turn
    glob = rot @ body_rotations
    world_from_head = torch.zeros(num_frames, 4, 4, dtype=torch.float64)
    world_from_head[:, :3, :3] = glob[:, 0]
    world_from_head[:, :3, 3] = joints[:, 0]
    world_from_head[:, 3, 3] = 1.0
    f32 = torch.float32
    return Motion(joints_world=joints.to(f32), world_from_head=world_from_head.to(f32),
                  local_rotations=local.to(f32), global_rotations=glob.to(f32),
                  world_from_root=world_from_root.to(f32), joint_angles=torch.from_numpy(angles).to(f32),
                  activity=torch.from_numpy(activity).long(), bone_scales=subject.bone_scales.clone())
