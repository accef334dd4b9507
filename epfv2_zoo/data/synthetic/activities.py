"""The classic ten activities of the synthetic motion (what the bundled ``epfv2-small.synth`` was trained on).

Each is a segment function of :mod:`~epfv2_zoo.data.synthetic.poses`; :data:`ACTIVITY_WEIGHTS` are their draw
probabilities and :data:`MIN_SECONDS` the shortest segment of the kinds that need time to get down and up again.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from epfv2_zoo.data.synthetic.poses import Pose, SegmentFn, envelope, gait, smooth_noise

ACTIVITIES = ("idle", "walk", "turn", "gesture", "reach", "crouch", "bend", "sit", "look", "kick")
#: Probability of each activity when a segment is drawn (same order as :data:`ACTIVITIES`).
ACTIVITY_WEIGHTS = (0.04, 0.24, 0.07, 0.14, 0.12, 0.08, 0.07, 0.07, 0.11, 0.06)


def _walk(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    phase = 2.0 * np.pi * rng.uniform(0.8, 1.0) * tau + rng.uniform(0, 2 * np.pi)
    gait(p, phase, rng.uniform(16.0, 28.0), rng.uniform(38.0, 52.0), rng.uniform(10.0, 30.0))
    p.add("spine_flex", rng.uniform(0.0, 8.0))
    p.look(25.0 * smooth_noise(rng, tau, 1.5), rng.uniform(0.0, 20.0) + 8.0 * smooth_noise(rng, tau, 1.2))
    kind = rng.integers(3)
    if kind == 0:
        rate = np.zeros_like(tau)
    elif kind == 1:
        rate = np.full_like(tau, np.radians(rng.uniform(-45.0, 45.0)))
    else:
        rate = np.radians(50.0) * smooth_noise(rng, tau, 1.5)
    return p.a, rate


def _turn(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    gait(p, 2.0 * np.pi * 1.0 * tau, 7.0, 28.0, 5.0)
    rate = np.radians(rng.uniform(55.0, 100.0) * rng.choice([-1.0, 1.0])) * envelope(tau, dur, 0.5)
    p.look(np.degrees(rate) * 0.25, 10.0)
    return p.a, rate


def _idle(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    p.add("pelvis_roll", 3.0 * smooth_noise(rng, tau, 2.0))
    p.add("spine_bend", 3.0 * smooth_noise(rng, tau, 2.0))
    for side in ("l", "r"):
        p.add(f"{side}_sh_flex", 8.0 * smooth_noise(rng, tau, 1.5))
        p.add(f"{side}_elbow", 10.0 * (1.0 + smooth_noise(rng, tau, 1.5)))
    p.look(20.0 * smooth_noise(rng, tau, 2.0), 10.0 * smooth_noise(rng, tau, 2.0))
    return p.a, np.zeros_like(tau)


def _gesture(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    env = envelope(tau, dur, 0.6)
    sides = [("l",), ("r",), ("l", "r")][rng.integers(3)]
    for side in sides:
        period = rng.uniform(0.4, 1.0)
        p.add(f"{side}_sh_flex", env * (35.0 + 40.0 * smooth_noise(rng, tau, period)))
        p.add(f"{side}_sh_abd", env * (15.0 + 20.0 * smooth_noise(rng, tau, period)))
        p.add(f"{side}_sh_horiz", env * (25.0 + 30.0 * smooth_noise(rng, tau, period)))
        p.add(f"{side}_sh_twist", env * 25.0 * smooth_noise(rng, tau, period))
        p.add(f"{side}_elbow", env * (55.0 + 40.0 * smooth_noise(rng, tau, period)))
        p.add(f"{side}_wrist", env * 30.0 * smooth_noise(rng, tau, period))
    p.look(20.0 * smooth_noise(rng, tau, 1.5), 12.0 + 10.0 * smooth_noise(rng, tau, 1.5))
    return p.a, np.zeros_like(tau)


def _reach(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    env = envelope(tau, dur, min(0.8, dur / 3.0))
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
    p.look(15.0 * smooth_noise(rng, tau, 2.0), env * (35.0, 15.0, -25.0)[height])
    return p.a, np.zeros_like(tau)


def _crouch(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    env = envelope(tau, dur, min(0.9, dur / 3.0))
    depth = rng.uniform(0.6, 1.0)
    p.both("hip_flex", env * 95.0 * depth)
    p.both("knee", env * 125.0 * depth)
    p.add("pelvis_pitch", env * 20.0 * depth)
    p.add("spine_flex", env * 25.0 * depth)
    p.both("sh_flex", env * rng.uniform(20.0, 60.0))
    p.both("elbow", env * rng.uniform(20.0, 60.0))
    p.look(20.0 * smooth_noise(rng, tau, 2.0), env * 20.0)
    return p.a, np.zeros_like(tau)


def _bend(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    env = envelope(tau, dur, min(0.9, dur / 3.0))
    pelvis, spine = rng.uniform(20.0, 45.0), rng.uniform(25.0, 55.0)
    p.add("pelvis_pitch", env * pelvis)
    p.add("spine_flex", env * spine)
    p.both("knee", env * rng.uniform(0.0, 20.0))
    p.both("sh_flex", env * 0.9 * (pelvis + spine))  # arms hang towards the floor
    p.add("spine_twist", env * 15.0 * smooth_noise(rng, tau, 2.0))
    p.look(10.0 * smooth_noise(rng, tau, 2.0), -env * 15.0)
    return p.a, np.zeros_like(tau)


def _sit(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    env = envelope(tau, dur, min(1.1, dur / 3.0))
    p.both("hip_flex", env * rng.uniform(80.0, 95.0))
    p.both("knee", env * rng.uniform(80.0, 100.0))
    p.add("pelvis_pitch", env * rng.uniform(-8.0, 5.0))
    # Leaning forward while getting up and down: largest during the ramps.
    p.add("spine_flex", 60.0 * env * (1.0 - env) + 5.0 * env)
    p.both("sh_flex", env * rng.uniform(20.0, 45.0))
    p.both("elbow", env * rng.uniform(40.0, 80.0))
    p.look(25.0 * smooth_noise(rng, tau, 2.0), 10.0 * smooth_noise(rng, tau, 2.0))
    return p.a, np.zeros_like(tau)


def _look(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    env = envelope(tau, dur, 0.6)
    yaw = env * 75.0 * smooth_noise(rng, tau, rng.uniform(0.8, 1.6))
    p.look(yaw, env * (5.0 + 40.0 * smooth_noise(rng, tau, rng.uniform(0.8, 1.6))))
    p.add("spine_twist", 0.2 * yaw)
    return p.a, np.zeros_like(tau)


def _kick(rng: np.random.Generator, tau: np.ndarray, dur: float) -> tuple[np.ndarray, np.ndarray]:
    p = Pose(len(tau))
    kick, stand = ("l", "r") if rng.random() < 0.5 else ("r", "l")
    env = envelope(tau, dur, 0.5)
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
    p.add(f"{kick}_ankle", knee_curve - hip_curve + 20.0 * envelope(tau - t0 + 0.2, 1.5, 0.4))
    p.add(f"{stand}_knee", env * 10.0)
    p.add(f"{stand}_hip_flex", env * 5.0)
    p.both("sh_abd", env * rng.uniform(20.0, 45.0))
    p.add("spine_flex", -env * 8.0)
    p.look(10.0 * smooth_noise(rng, tau, 2.0), env * 25.0)
    return p.a, np.zeros_like(tau)


SEGMENTS: dict[str, SegmentFn] = {
    "idle": _idle, "walk": _walk, "turn": _turn, "gesture": _gesture, "reach": _reach, "crouch": _crouch,
    "bend": _bend, "sit": _sit, "look": _look, "kick": _kick,
}
MIN_SECONDS = {"sit": 3.5, "kick": 2.6, "crouch": 2.5, "reach": 2.0, "bend": 2.5}
