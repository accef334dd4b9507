"""The vocabulary of procedural motion: anatomical angles, their limits, time profiles and the pose builder.

Angles are degrees; left and right limbs are mirror-symmetric (the same value mirrors the movement). Arms: flexion
forward, abduction from hanging (0) to the T-pose (90), horizontal = towards the body midline; elbow / knee 0 =
straight; ankle > 0 = toes down; hip flexion is relative to the vertical (the pelvis tilt is added back later).
A *segment function* maps ``(rng, local time tau (n,) s, duration s)`` to ``(angles (n, P), turn rate (n,) rad/s)``
(and optionally whole-body extras); :mod:`~epfv2_zoo.data.synthetic.activities` holds the classic ones,
:mod:`~epfv2_zoo.data.synthetic.motion_kinds` the wider repertoire.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline

SIDE_ANGLES = ("clav_elev", "sh_flex", "sh_abd", "sh_horiz", "sh_twist", "elbow", "wrist",
                "hip_flex", "hip_abd", "hip_rot", "knee", "ankle")
#: Anatomical angles (degrees). Arms: flexion forward, abduction from hanging (0) to the T-pose (90),
#: horizontal = towards the body midline; elbow/knee 0 = straight; ankle > 0 = toes down.
ANGLE_NAMES: tuple[str, ...] = (
    "pelvis_pitch", "pelvis_roll", "pelvis_yaw", "spine_flex", "spine_bend", "spine_twist",
    "neck_pitch", "neck_yaw", "head_pitch", "head_yaw", "head_roll",
) + tuple(f"{s}_{n}" for s in ("l", "r") for n in SIDE_ANGLES)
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


def ramp(x: np.ndarray) -> np.ndarray:
    """Smoothstep of ``x`` clipped to [0, 1] (C1 continuous)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def envelope(tau: np.ndarray, dur: float, rise: float) -> np.ndarray:
    """1 inside ``[rise, dur - rise]`` seconds, smooth ramps to 0 at ``0`` and ``dur``, 0 outside."""
    return ramp(tau / rise) * ramp((dur - tau) / rise)


def smooth_noise(rng: np.random.Generator, tau: np.ndarray, period: float) -> np.ndarray:
    """A smooth random curve of roughly unit amplitude: a cubic spline through uniform keys every
    ``period`` seconds (C2 continuous)."""
    t0, t1 = float(tau.min()) - period, float(tau.max()) + period
    keys = np.arange(t0, t1 + period, period)
    return CubicSpline(keys, rng.uniform(-1.0, 1.0, size=keys.shape))(tau)


class Pose:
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
SegmentFn = Callable[[np.random.Generator, np.ndarray, float], tuple[np.ndarray, np.ndarray]]


def gait(p: Pose, phase: np.ndarray, hip_amp: float, knee_amp: float, arm_amp: float) -> None:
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
