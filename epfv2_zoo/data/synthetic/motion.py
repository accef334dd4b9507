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
from typing import Callable, Sequence

import numpy as np
import torch
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.ndimage import gaussian_filter1d

from epfv2_zoo.body import EGOBODY3M_SKELETON, forward_kinematics
from epfv2_zoo.data.synthetic.subject import PRIMITIVES, Subject, sample_subject

Tensor = torch.Tensor

FPS = 30.0
ACTIVITIES = ("idle", "walk", "turn", "gesture", "reach", "crouch", "bend", "sit", "look", "kick")
#: Probability of each activity when a segment is drawn (same order as :data:`ACTIVITIES`).
ACTIVITY_WEIGHTS = (0.04, 0.24, 0.07, 0.14, 0.12, 0.08, 0.07, 0.07, 0.11, 0.06)

_SIDE_ANGLES = ("clav_elev", "sh_flex", "sh_abd", "sh_horiz", "sh_twist", "elbow", "wrist",
                "hip_flex", "hip_abd", "hip_rot", "knee", "ankle")
#: Anatomical angles (degrees). Arms: flexion forward, abduction from hanging (0) to the T-pose (90),
#: horizontal = towards the body midline; elbow/knee 0 = straight; ankle > 0 = toes down.
ANGLE_NAMES: tuple[str, ...] = (
    "pelvis_pitch", "pelvis_roll", "pelvis_yaw", "spine_flex", "spine_bend", "spine_twist",
    "neck_pitch", "neck_yaw", "head_pitch", "head_yaw", "head_roll",
) + tuple(f"{s}_{n}" for s in ("l", "r") for n in _SIDE_ANGLES)
IDX = {n: i for i, n in enumerate(ANGLE_NAMES)}

_SIDE_LIMITS = {
    "clav_elev": (-10, 30), "sh_flex": (-50, 175), "sh_abd": (-5, 170), "sh_horiz": (-40, 100),
    "sh_twist": (-60, 60), "elbow": (0, 145), "wrist": (-60, 60), "hip_flex": (-30, 125),
    "hip_abd": (-20, 45), "hip_rot": (-40, 40), "knee": (0, 145), "ankle": (-35, 45),
}
#: Per-angle limits (degrees) applied to the *local* joint angles.
ANGLE_LIMITS: dict[str, tuple[float, float]] = {
    "pelvis_pitch": (-20, 50), "pelvis_roll": (-15, 15), "pelvis_yaw": (-30, 30),
    "spine_flex": (-25, 80), "spine_bend": (-30, 30), "spine_twist": (-45, 45),
    "neck_pitch": (-45, 50), "neck_yaw": (-50, 50), "head_pitch": (-40, 40), "head_yaw": (-40, 40),
    "head_roll": (-20, 20),
    **{f"{s}_{n}": lim for s in ("l", "r") for n, lim in _SIDE_LIMITS.items()},
}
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


# ----------------------------------------------------------------------------------- time profiles
def _ramp(x: np.ndarray) -> np.ndarray:
    """Smoothstep of ``x`` clipped to [0, 1] (C1 continuous)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _envelope(tau: np.ndarray, dur: float, rise: float) -> np.ndarray:
    """1 inside ``[rise, dur - rise]`` seconds, smooth ramps to 0 at ``0`` and ``dur``, 0 outside."""
    return _ramp(tau / rise) * _ramp((dur - tau) / rise)


def _smooth_noise(rng: np.random.Generator, tau: np.ndarray, period: float) -> np.ndarray:
    """A smooth random curve of roughly unit amplitude: a cubic spline through uniform keys every
    ``period`` seconds (C2 continuous)."""
    t0, t1 = float(tau.min()) - period, float(tau.max()) + period
    keys = np.arange(t0, t1 + period, period)
    return CubicSpline(keys, rng.uniform(-1.0, 1.0, size=keys.shape))(tau)


class _Pose:
    """Angle curves of one segment: ``(n, len(ANGLE_NAMES))`` degrees, starting at the neutral stance."""

    NEUTRAL = {"l_sh_abd": 8.0, "r_sh_abd": 8.0, "l_elbow": 12.0, "r_elbow": 12.0, "l_knee": 4.0,
               "r_knee": 4.0, "l_hip_flex": 2.0, "r_hip_flex": 2.0, "head_pitch": 8.0, "spine_flex": 3.0}

    def __init__(self, n: int) -> None:
        self.a = np.zeros((n, len(ANGLE_NAMES)))
        for k, v in self.NEUTRAL.items():
            self.a[:, IDX[k]] = v

    def add(self, name: str, value: np.ndarray | float) -> None:
        self.a[:, IDX[name]] += value

    def set(self, name: str, value: np.ndarray | float) -> None:
        self.a[:, IDX[name]] = value

    def both(self, name: str, value: np.ndarray | float) -> None:
        self.add(f"l_{name}", value)
        self.add(f"r_{name}", value)

    def look(self, yaw: np.ndarray | float, pitch: np.ndarray | float) -> None:
        """Gaze change shared 40 / 60 between neck and head."""
        self.add("neck_yaw", 0.4 * yaw)
        self.add("head_yaw", 0.6 * yaw)
        self.add("neck_pitch", 0.4 * pitch)
        self.add("head_pitch", 0.6 * pitch)


# A segment function: (rng, local time in s (n,), duration s) -> (angles (n, P), turn rate rad/s (n,)).
_SegmentFn = Callable[[np.random.Generator, np.ndarray, float], tuple[np.ndarray, np.ndarray]]


def _gait(p: _Pose, phase: np.ndarray, hip_amp: float, knee_amp: float, arm_amp: float) -> None:
    """Leg swing, knee flexion in early swing, arm counter-swing and pelvis / trunk counter-rotation."""
    for side, off in (("l", 0.0), ("r", np.pi)):
        ph = phase + off
        p.add(f"{side}_hip_flex", hip_amp * np.sin(ph))
        p.add(f"{side}_knee", knee_amp * ((1.0 + np.cos(ph + 0.5)) / 2.0) ** 3)
        p.add(f"{side}_ankle", 8.0 * ((1.0 + np.cos(ph + 1.6)) / 2.0) ** 4)  # toe-off push
        p.add(f"{side}_sh_flex", -arm_amp * np.sin(ph))
        p.add(f"{side}_elbow", 0.5 * arm_amp * (1.0 - np.sin(ph)) / 2.0)
    p.add("pelvis_yaw", -0.2 * hip_amp * np.sin(phase))
    p.add("spine_twist", 0.25 * hip_amp * np.sin(phase))
    p.add("pelvis_roll", 2.0 * np.sin(2.0 * phase))


def _walk(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    phase = 2.0 * np.pi * rng.uniform(0.8, 1.0) * tau + rng.uniform(0, 2 * np.pi)
    _gait(p, phase, rng.uniform(16.0, 28.0), rng.uniform(38.0, 52.0), rng.uniform(10.0, 30.0))
    p.add("spine_flex", rng.uniform(0.0, 8.0))
    p.look(25.0 * _smooth_noise(rng, tau, 1.5), rng.uniform(0.0, 20.0) + 8.0 * _smooth_noise(rng, tau, 1.2))
    kind = rng.integers(3)
    if kind == 0:
        rate = np.zeros_like(tau)
    elif kind == 1:
        rate = np.full_like(tau, np.radians(rng.uniform(-45.0, 45.0)))
    else:
        rate = np.radians(50.0) * _smooth_noise(rng, tau, 1.5)
    return p.a, rate


def _turn(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    _gait(p, 2.0 * np.pi * 1.0 * tau, 7.0, 28.0, 5.0)
    rate = np.radians(rng.uniform(55.0, 100.0) * rng.choice([-1.0, 1.0])) * _envelope(tau, dur, 0.5)
    p.look(np.degrees(rate) * 0.25, 10.0)
    return p.a, rate


def _idle(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    p.add("pelvis_roll", 3.0 * _smooth_noise(rng, tau, 2.0))
    p.add("spine_bend", 3.0 * _smooth_noise(rng, tau, 2.0))
    for side in ("l", "r"):
        p.add(f"{side}_sh_flex", 8.0 * _smooth_noise(rng, tau, 1.5))
        p.add(f"{side}_elbow", 10.0 * (1.0 + _smooth_noise(rng, tau, 1.5)))
    p.look(20.0 * _smooth_noise(rng, tau, 2.0), 10.0 * _smooth_noise(rng, tau, 2.0))
    return p.a, np.zeros_like(tau)


def _gesture(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    env = _envelope(tau, dur, 0.6)
    sides = [("l",), ("r",), ("l", "r")][rng.integers(3)]
    for side in sides:
        period = rng.uniform(0.4, 1.0)
        p.add(f"{side}_sh_flex", env * (35.0 + 40.0 * _smooth_noise(rng, tau, period)))
        p.add(f"{side}_sh_abd", env * (15.0 + 20.0 * _smooth_noise(rng, tau, period)))
        p.add(f"{side}_sh_horiz", env * (25.0 + 30.0 * _smooth_noise(rng, tau, period)))
        p.add(f"{side}_sh_twist", env * 25.0 * _smooth_noise(rng, tau, period))
        p.add(f"{side}_elbow", env * (55.0 + 40.0 * _smooth_noise(rng, tau, period)))
        p.add(f"{side}_wrist", env * 30.0 * _smooth_noise(rng, tau, period))
    p.look(20.0 * _smooth_noise(rng, tau, 1.5), 12.0 + 10.0 * _smooth_noise(rng, tau, 1.5))
    return p.a, np.zeros_like(tau)


def _reach(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    env = _envelope(tau, dur, min(0.8, dur / 3.0))
    height = rng.integers(3)  # 0 low, 1 mid, 2 high
    flex = (55.0, 90.0, 160.0)[height] + rng.uniform(-15.0, 10.0)
    sides = [("l",), ("r",), ("l", "r")][rng.integers(3)]
    for side in sides:
        p.add(f"{side}_sh_flex", env * flex)
        p.add(f"{side}_sh_horiz", env * rng.uniform(-20.0, 45.0))
        p.add(f"{side}_elbow", env * rng.uniform(-10.0, 15.0))
    if height == 0:
        p.add("pelvis_pitch", env * rng.uniform(15.0, 30.0))
        p.add("spine_flex", env * rng.uniform(20.0, 40.0))
        bend = rng.uniform(20.0, 50.0)
        p.both("hip_flex", env * bend)
        p.both("knee", env * 1.6 * bend)
    p.look(15.0 * _smooth_noise(rng, tau, 2.0), env * (35.0, 15.0, -25.0)[height])
    return p.a, np.zeros_like(tau)


def _crouch(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    env = _envelope(tau, dur, min(0.9, dur / 3.0))
    depth = rng.uniform(0.6, 1.0)
    p.both("hip_flex", env * 95.0 * depth)
    p.both("knee", env * 125.0 * depth)
    p.add("pelvis_pitch", env * 20.0 * depth)
    p.add("spine_flex", env * 25.0 * depth)
    p.both("sh_flex", env * rng.uniform(20.0, 60.0))
    p.both("elbow", env * rng.uniform(20.0, 60.0))
    p.look(20.0 * _smooth_noise(rng, tau, 2.0), env * 20.0)
    return p.a, np.zeros_like(tau)


def _bend(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    env = _envelope(tau, dur, min(0.9, dur / 3.0))
    pelvis, spine = rng.uniform(20.0, 45.0), rng.uniform(25.0, 55.0)
    p.add("pelvis_pitch", env * pelvis)
    p.add("spine_flex", env * spine)
    p.both("knee", env * rng.uniform(0.0, 20.0))
    p.both("sh_flex", env * 0.9 * (pelvis + spine))  # arms hang towards the floor
    p.add("spine_twist", env * 15.0 * _smooth_noise(rng, tau, 2.0))
    p.look(10.0 * _smooth_noise(rng, tau, 2.0), -env * 15.0)
    return p.a, np.zeros_like(tau)


def _sit(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    env = _envelope(tau, dur, min(1.1, dur / 3.0))
    p.both("hip_flex", env * rng.uniform(80.0, 95.0))
    p.both("knee", env * rng.uniform(80.0, 100.0))
    p.add("pelvis_pitch", env * rng.uniform(-8.0, 5.0))
    # Leaning forward while getting up and down: largest during the ramps.
    p.add("spine_flex", 60.0 * env * (1.0 - env) + 5.0 * env)
    p.both("sh_flex", env * rng.uniform(20.0, 45.0))
    p.both("elbow", env * rng.uniform(40.0, 80.0))
    p.look(25.0 * _smooth_noise(rng, tau, 2.0), 10.0 * _smooth_noise(rng, tau, 2.0))
    return p.a, np.zeros_like(tau)


def _look(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    env = _envelope(tau, dur, 0.6)
    yaw = env * 75.0 * _smooth_noise(rng, tau, rng.uniform(0.8, 1.6))
    p.look(yaw, env * (5.0 + 40.0 * _smooth_noise(rng, tau, rng.uniform(0.8, 1.6))))
    p.add("spine_twist", 0.2 * yaw)
    return p.a, np.zeros_like(tau)


def _kick(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = _Pose(len(tau))
    kick, stand = ("l", "r") if rng.random() < 0.5 else ("r", "l")
    env = _envelope(tau, dur, 0.5)
    # Key poses (s, hip flexion, knee): rest, wind-up, strike, recover.
    # The kick is over 0.8 s before the segment ends, so the cross-fade never mixes a swinging leg into
    # the next segment (that can push a foot through the floor).
    t0 = rng.uniform(0.5, max(0.6, dur - 1.9))
    strength = rng.uniform(0.7, 1.0)
    keys_t = np.array([-10.0, t0, t0 + 0.35, t0 + 0.6, t0 + 1.1, dur + 10.0])
    hip = np.array([0.0, 0.0, -20.0, 80.0, 0.0, 0.0]) * strength
    knee = np.array([0.0, 0.0, 85.0, 5.0, 0.0, 0.0]) * strength
    hip_curve = PchipInterpolator(keys_t, hip)(tau)  # monotone pieces: no overshoot past the keys
    knee_curve = PchipInterpolator(keys_t, knee)(tau)
    p.add(f"{kick}_hip_flex", hip_curve)
    p.add(f"{kick}_knee", knee_curve)
    # Ankle is authored relative to a flat foot (hip - knee is added later): point the toes instead.
    p.add(f"{kick}_ankle", knee_curve - hip_curve + 20.0 * _envelope(tau - t0 + 0.2, 1.5, 0.4))
    p.add(f"{stand}_knee", env * 10.0)
    p.add(f"{stand}_hip_flex", env * 5.0)
    p.both("sh_abd", env * rng.uniform(20.0, 45.0))
    p.add("spine_flex", -env * 8.0)
    p.look(10.0 * _smooth_noise(rng, tau, 2.0), env * 25.0)
    return p.a, np.zeros_like(tau)


_SEGMENTS: dict[str, _SegmentFn] = {
    "idle": _idle, "walk": _walk, "turn": _turn, "gesture": _gesture, "reach": _reach, "crouch": _crouch,
    "bend": _bend, "sit": _sit, "look": _look, "kick": _kick,
}
_MIN_SECONDS = {"sit": 3.5, "kick": 2.6, "crouch": 2.5, "reach": 2.0, "bend": 2.5}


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
        a = {n: g[f"{s}_{n}"] for n in _SIDE_ANGLES}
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
    from epfv2_zoo.data.synthetic.motion_kinds import WIDE_KINDS

    return ACTIVITIES + WIDE_KINDS


def _catalogue() -> tuple[tuple[str, ...], tuple[float, ...], dict, dict]:
    """(names, draw weights, segment functions, minimum seconds) of every kind."""
    from epfv2_zoo.data.synthetic import motion_kinds as wide

    return (ACTIVITIES + wide.WIDE_KINDS, ACTIVITY_WEIGHTS + wide.WIDE_WEIGHTS, {**_SEGMENTS, **wide.WIDE_SEGMENTS},
            {**_MIN_SECONDS, **wide.WIDE_MIN_SECONDS})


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
        rise = _ramp((frames - (start - half)) / _BLEND_FRAMES) if k > 0 else np.ones(num_frames)
        fall = 1.0 - _ramp((frames - (start + length - half)) / _BLEND_FRAMES) if k < len(schedule) - 1 \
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
                    activities: Sequence[str] | None = None) -> Motion:
    """A procedural full-body motion, deterministic from ``seed``.

    Args:
        seed: the random seed (segment schedule, angle curves, start position and heading).
        num_frames: T, at :data:`FPS` (30).
        subject: the body (bone scales, foot radius); ``None`` = ``sample_subject(seed)``.
        activities: the kinds to draw segments from: any of :func:`all_kinds` (default: the classic
            :data:`ACTIVITIES`, the motions the bundled weights were trained on). A set with any wider kind also
            turns on the whole-body tilt and the wider floor contacts (module :mod:`motion_kinds`).

    Returns:
        :class:`Motion` in the world frame (y-up, metres, floor ``y = 0``).
    """
    if num_frames < 2:
        raise ValueError(f"num_frames must be >= 2, got {num_frames}")
    subject = subject if subject is not None else sample_subject(seed)
    rng = np.random.default_rng([int(seed), 7])
    angles, rate, activity, extras = blend_segments(rng, num_frames, activities)
    angles = local_angles(angles)
    local = torch.from_numpy(local_rotations_from_angles(angles))
    scales = subject.bone_scales.to(torch.float64)
    body = forward_kinematics(EGOBODY3M_SKELETON, local, scales)
    body_positions, body_rotations = body.positions, body.global_rotations
    wide = activities is not None and any(a not in ACTIVITIES for a in activities)
    if wide:  # the wider repertoire: whole-body tilt, and the body resting on whatever touches the floor
        from epfv2_zoo.data.synthetic.motion_kinds import WIDE_CONTACT_JOINTS

        body_positions, body_rotations, turn = _tilt(body_positions, body_rotations, extras["pitch"], extras["roll"])
        contact_joints = WIDE_CONTACT_JOINTS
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
