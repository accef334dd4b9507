"""The wider motion repertoire of the synthetic rig (:data:`WIDE_KINDS`), beyond the classic ten activities.

Each kind is a segment function like those of :mod:`epfv2_zoo.data.synthetic.motion`: ``(rng, local time tau (n,)
in s, duration s) -> (angles (n, P) degrees, turn rate (n,) rad/s, extras)``, its parameters drawn per segment from
``rng`` (so per subject and clip). ``extras`` carries whole-body curves the classic kinds never need:

* ``lift`` (m): the body raised above its floor contact (the flight of a jump or a run);
* ``pitch`` (degrees, + = forward): the whole body tilted about its pelvis (crawling on hands and knees, lying);
* ``roll`` (degrees): the whole body turned about its own long axis before the pitch (rolling over while lying).

Floor contact and foot lock then use more contact points than the feet (knees, hands, pelvis, spine, head:
:data:`WIDE_CONTACT_JOINTS`), so a kneeling, crawling or lying body rests on what touches the floor.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from epfv2_zoo.body import EGOBODY3M_SKELETON
from epfv2_zoo.data.synthetic.poses import Pose, envelope, gait, smooth_noise

#: The kinds added by this module, in the order their activity indices follow the classic ten.
WIDE_KINDS = ("run", "side_step", "back_step", "stairs", "jump", "hop", "kneel", "crawl", "lie", "throw", "punch",
              "dance", "walk_asym")
#: Draw weights of the wide kinds (relative to the classic ones' weights, which sum to one).
WIDE_WEIGHTS = (0.08, 0.05, 0.05, 0.05, 0.05, 0.04, 0.05, 0.04, 0.04, 0.04, 0.04, 0.05, 0.06)
#: Shortest segment (s) of each kind that needs time to get down and up again.
WIDE_MIN_SECONDS = {"kneel": 4.0, "crawl": 4.0, "lie": 5.5, "jump": 2.2, "throw": 2.0}
#: Floor and foot-lock contact points when the repertoire is wide: the feet, knees, wrists, pelvis, spine, head.
WIDE_CONTACT_JOINTS = tuple(EGOBODY3M_SKELETON.joint_names.index(f"b_{name}") for name in (
    "r_subtalar", "r_transversetarsal", "l_subtalar", "l_transversetarsal", "r_leg", "l_leg", "l_wrist", "r_wrist",
    "spine0", "spine2", "head"))


def _keys(tau: np.ndarray, times: list[float], values: list[float]) -> np.ndarray:
    """A monotone-piecewise curve through ``(times, values)`` keys (no overshoot), held flat outside them."""
    t = np.concatenate([[times[0] - 10.0], times, [times[-1] + 10.0]])
    v = np.concatenate([[values[0]], values, [values[-1]]])
    return PchipInterpolator(t, v)(tau)


def _run(rng, tau, dur):
    p = Pose(len(tau))
    speed = rng.uniform(0.0, 1.0)  # a jog (0) to a run (1)
    phase = 2.0 * np.pi * (1.15 + 0.3 * speed) * tau + rng.uniform(0, 2 * np.pi)
    gait(p, phase, 24.0 + 12.0 * speed, 50.0 + 30.0 * speed, 20.0 + 20.0 * speed)
    p.both("elbow", rng.uniform(60.0, 90.0))
    p.both("hip_flex", 6.0)
    p.add("spine_flex", 5.0 + 10.0 * speed)
    p.look(15.0 * smooth_noise(rng, tau, 1.5), 10.0 + 5.0 * smooth_noise(rng, tau, 1.5))
    lift = (0.015 + 0.045 * speed) * np.maximum(0.0, np.sin(2.0 * phase)) ** 2 * envelope(tau, dur, 0.4)
    rate = np.radians(30.0) * smooth_noise(rng, tau, 2.0) if rng.random() < 0.5 else np.zeros_like(tau)
    return p.a, rate, {"lift": lift}


def _side_step(rng, tau, dur):
    """Sideways steps: the leading leg swings out, then, planted, closes in while the trailing foot follows."""
    p = Pose(len(tau))
    lead, trail = ("l", "r") if rng.random() < 0.5 else ("r", "l")
    width = rng.uniform(12.0, 22.0)
    u = np.mod(2.0 * np.pi * rng.uniform(0.6, 1.1) * tau, 2.0 * np.pi) / (2.0 * np.pi)
    env = envelope(tau, dur, 0.5)
    first = u < 0.5
    ramp = np.where(first, 2.0 * u, 2.0 * (1.0 - u))  # 0 -> 1 -> 0 over a cycle
    abd = width * ramp * ramp * (3.0 - 2.0 * ramp) * env
    p.add(f"{lead}_hip_abd", abd)
    for side, lifted in ((lead, first), (trail, ~first)):
        up = np.where(lifted, np.abs(np.sin(2.0 * np.pi * u)), 0.0) * env
        p.add(f"{side}_knee", 30.0 * up)
        p.add(f"{side}_hip_flex", 15.0 * up)
    p.both("sh_abd", 10.0 * env)
    p.look(20.0 * smooth_noise(rng, tau, 2.0), 10.0)
    return p.a, np.zeros_like(tau), {}


def _back_step(rng, tau, dur):
    """Walking backwards: the gait run in reverse (short steps, upright, an occasional glance back)."""
    p = Pose(len(tau))
    phase = -2.0 * np.pi * rng.uniform(0.6, 0.9) * tau + rng.uniform(0, 2 * np.pi)
    gait(p, phase, rng.uniform(10.0, 18.0), rng.uniform(25.0, 40.0), rng.uniform(5.0, 15.0))
    p.add("spine_flex", -rng.uniform(0.0, 6.0))
    p.look(50.0 * smooth_noise(rng, tau, 2.5), 5.0)
    return p.a, np.zeros_like(tau), {}


def _stairs(rng, tau, dur):
    """Stairs-like stepping: alternate high knee raises (as climbing steps), arms swinging."""
    p = Pose(len(tau))
    phase = 2.0 * np.pi * rng.uniform(0.45, 0.8) * tau + rng.uniform(0, 2 * np.pi)
    height = rng.uniform(0.6, 1.0)
    for side, off in (("l", 0.0), ("r", np.pi)):
        up = np.maximum(0.0, np.sin(phase + off)) ** 1.5
        p.add(f"{side}_hip_flex", 75.0 * height * up)
        p.add(f"{side}_knee", 95.0 * height * up)
        p.add(f"{side}_sh_flex", -20.0 * np.sin(phase + off))
    p.add("spine_flex", 6.0)
    p.look(15.0 * smooth_noise(rng, tau, 2.0), 20.0)
    return p.a, np.zeros_like(tau), {}


def _jump(rng, tau, dur):
    """One or two two-foot jumps: crouch with the arms back, take off with the arms up, fly, land in a crouch."""
    p = Pose(len(tau))
    hip, knee, arms, lift = (np.zeros_like(tau) for _ in range(4))
    start = rng.uniform(0.4, 0.7)
    for _ in range(1 + int(rng.random() < 0.4 and dur > 3.5)):
        height = rng.uniform(0.12, 0.35)
        flight = np.sqrt(8.0 * height / 9.81)
        t0 = start + 0.8
        k = [start, start + 0.45, t0, t0 + flight, t0 + flight + 0.3, t0 + flight + 0.8]
        hip += _keys(tau, k, [0.0, 55.0, 0.0, 15.0, 40.0, 0.0])
        knee += _keys(tau, k, [0.0, 80.0, 5.0, 25.0, 65.0, 0.0])
        arms += _keys(tau, k, [0.0, -35.0, 110.0, 90.0, 20.0, 0.0])
        x = np.clip((tau - t0) / flight, 0.0, 1.0)
        lift += 4.0 * height * x * (1.0 - x)
        start = k[-1] + 0.3
    p.both("hip_flex", hip)
    p.both("knee", knee)
    p.add("pelvis_pitch", 0.3 * hip)
    p.both("sh_flex", arms)
    p.look(10.0 * smooth_noise(rng, tau, 2.0), 10.0)
    return p.a, np.zeros_like(tau), {"lift": lift}


def _hop(rng, tau, dur):
    """Hopping on one foot, the other leg held up."""
    p = Pose(len(tau))
    up, stand = ("l", "r") if rng.random() < 0.5 else ("r", "l")
    env = envelope(tau, dur, 0.5)
    p.add(f"{up}_knee", env * rng.uniform(60.0, 90.0))
    p.add(f"{up}_hip_flex", env * rng.uniform(15.0, 40.0))
    phase = 2.0 * np.pi * rng.uniform(1.5, 2.2) * tau
    bounce = np.maximum(0.0, np.sin(phase))
    p.add(f"{stand}_knee", env * 25.0 * (1.0 - bounce))
    p.add(f"{stand}_hip_flex", env * 12.0 * (1.0 - bounce))
    p.both("sh_abd", env * rng.uniform(20.0, 50.0))
    lift = env * rng.uniform(0.04, 0.1) * bounce ** 2
    return p.a, np.zeros_like(tau), {"lift": lift}


def _kneel(rng, tau, dur):
    """Getting down on one or both knees, staying, getting up again."""
    p = Pose(len(tau))
    env = envelope(tau, dur, min(1.2, dur / 3.0))
    # a shin on the floor: thigh about upright and the knee bent past 90 degrees (its ankle above the knee)
    if rng.random() < 0.5:  # both knees
        hip = rng.uniform(0.0, 12.0)
        p.both("hip_flex", env * hip)
        p.both("knee", env * (hip + rng.uniform(98.0, 108.0)))
    else:  # one knee down, the other foot planted in front
        front, back = ("l", "r") if rng.random() < 0.5 else ("r", "l")
        p.add(f"{front}_hip_flex", env * 90.0)
        p.add(f"{front}_knee", env * 95.0)
        p.add(f"{back}_hip_flex", env * -5.0)
        p.add(f"{back}_knee", env * rng.uniform(100.0, 110.0))
    p.add("spine_flex", 30.0 * env * (1.0 - env) + env * rng.uniform(0.0, 15.0))
    p.both("sh_flex", env * rng.uniform(10.0, 50.0))
    p.both("elbow", env * rng.uniform(20.0, 70.0))
    p.look(25.0 * smooth_noise(rng, tau, 2.0), env * 15.0)
    return p.a, np.zeros_like(tau), {}


def _crawl(rng, tau, dur):
    """Crawling on hands and knees: the body pitched forward, the diagonal limbs swinging together."""
    p = Pose(len(tau))
    env = envelope(tau, dur, min(1.2, dur / 3.0))
    phase = 2.0 * np.pi * rng.uniform(0.5, 0.9) * tau
    pitch = rng.uniform(78.0, 88.0)
    hip = rng.uniform(78.0, 90.0)
    p.both("hip_flex", env * hip)  # thighs about vertical once the body is pitched
    p.both("knee", env * (hip + rng.uniform(15.0, 30.0)))  # shins on the floor, feet off it
    p.both("sh_flex", env * (pitch + rng.uniform(-5.0, 5.0)))  # arms straight down to the hands
    p.both("elbow", env * 10.0)
    for side, off in (("l", 0.0), ("r", np.pi)):
        swing = np.sin(phase + off) * env
        p.add(f"{side}_sh_flex", 12.0 * swing)
        p.add(f"{side}_hip_flex", -10.0 * swing)
        p.add(f"{side}_knee", 15.0 * np.maximum(0.0, -swing))
        p.add(f"{side}_elbow", 15.0 * np.maximum(0.0, swing))
    p.look(15.0 * smooth_noise(rng, tau, 2.0), -env * 45.0)
    return p.a, np.zeros_like(tau), {"pitch": env * pitch}


def _lie(rng, tau, dur):
    """Lying down (on the back or the front), maybe rolling over, and getting up."""
    p = Pose(len(tau))
    env = envelope(tau, dur, min(1.5, dur / 3.5))
    side = -1.0 if rng.random() < 0.6 else 1.0  # -90: on the back, +90: on the front
    p.both("knee", env * rng.uniform(0.0, 25.0))
    p.both("sh_abd", env * rng.uniform(0.0, 30.0))
    p.both("elbow", env * rng.uniform(0.0, 40.0))
    # getting down and up goes through a seated crouch
    p.both("hip_flex", 70.0 * env * (1.0 - env) * 4.0 * 0.5)
    p.both("knee", 90.0 * env * (1.0 - env) * 4.0 * 0.5)
    roll = np.zeros_like(tau)
    if rng.random() < 0.5 and dur > 6.0:
        mid = dur / 2.0
        roll = _keys(tau, [mid - 0.7, mid + 0.7], [0.0, 180.0 * rng.choice([-1.0, 1.0])])
    p.look(20.0 * smooth_noise(rng, tau, 2.0), env * (-side) * 20.0)
    return p.a, np.zeros_like(tau), {"pitch": side * 88.0 * env, "roll": roll * env}


def _throw(rng, tau, dur):
    """An overarm throw: wind-up, release, follow-through, with the trunk turning."""
    p = Pose(len(tau))
    s = "l" if rng.random() < 0.5 else "r"
    t0 = rng.uniform(0.4, max(0.5, dur - 1.8))
    k = [t0, t0 + 0.5, t0 + 0.72, t0 + 1.0, t0 + 1.6]
    p.add(f"{s}_sh_flex", _keys(tau, k, [0.0, 150.0, 95.0, 40.0, 0.0]))
    p.add(f"{s}_sh_abd", _keys(tau, k, [0.0, 40.0, 20.0, 10.0, 0.0]))
    p.add(f"{s}_sh_horiz", _keys(tau, k, [0.0, -20.0, 20.0, 60.0, 0.0]))
    p.add(f"{s}_elbow", _keys(tau, k, [0.0, 100.0, 15.0, 25.0, 0.0]))
    sign = 1.0 if s == "l" else -1.0
    p.add("spine_twist", sign * _keys(tau, k, [0.0, 25.0, -20.0, -30.0, 0.0]))
    p.add("spine_flex", _keys(tau, k, [0.0, -5.0, 10.0, 20.0, 0.0]))
    p.look(10.0 * smooth_noise(rng, tau, 2.0), 5.0)
    return p.a, np.zeros_like(tau), {}


def _punch(rng, tau, dur):
    """Boxing: a guard with both fists up and quick straight punches of alternating arms."""
    p = Pose(len(tau))
    env = envelope(tau, dur, 0.5)
    p.both("sh_flex", env * rng.uniform(40.0, 60.0))
    p.both("sh_horiz", env * 30.0)
    p.both("elbow", env * rng.uniform(110.0, 130.0))
    t = rng.uniform(0.5, 0.9)
    side = "l"
    while t < dur - 0.6:
        bump = np.exp(-0.5 * ((tau - t) / 0.07) ** 2) * env
        p.add(f"{side}_sh_flex", 35.0 * bump)
        p.add(f"{side}_elbow", -115.0 * bump)
        p.add("spine_twist", (12.0 if side == "l" else -12.0) * bump)
        side = "r" if side == "l" else "l"
        t += rng.uniform(0.35, 0.9)
    p.both("knee", env * 15.0)
    p.look(8.0 * smooth_noise(rng, tau, 1.0), 5.0)
    return p.a, np.zeros_like(tau), {}


def _dance(rng, tau, dur):
    """Dance-like movement: rhythmic arms in their own phases, a knee bounce on the beat, the hips swaying."""
    p = Pose(len(tau))
    env = envelope(tau, dur, 0.6)
    beat = 2.0 * np.pi * rng.uniform(1.5, 2.3) * tau
    for side in ("l", "r"):
        a, b = rng.uniform(0, 2 * np.pi, size=2)
        p.add(f"{side}_sh_abd", env * (50.0 + 45.0 * np.sin(beat / 2.0 + a)))
        p.add(f"{side}_sh_flex", env * (40.0 + 55.0 * np.sin(beat / 2.0 + b)))
        p.add(f"{side}_elbow", env * (50.0 + 40.0 * np.sin(beat + a)))
        p.add(f"{side}_wrist", env * 25.0 * np.sin(beat + b))
    p.both("knee", env * 15.0 * (1.0 + np.sin(beat)) / 2.0)
    p.both("hip_flex", env * 8.0 * (1.0 + np.sin(beat)) / 2.0)
    p.add("pelvis_roll", env * 6.0 * np.sin(beat / 2.0))
    p.add("spine_bend", env * 8.0 * np.sin(beat / 2.0 + 1.0))
    p.look(20.0 * np.sin(beat / 4.0) * env, 5.0 * np.sin(beat))
    rate = np.radians(rng.uniform(-60.0, 60.0)) * envelope(tau, dur, 1.0) if rng.random() < 0.4 else \
        np.zeros_like(tau)
    return p.a, rate, {}


def _walk_asym(rng, tau, dur):
    """Walking with asymmetric arms: each arm its own swing amplitude and phase (one may hang or carry)."""
    p = Pose(len(tau))
    phase = 2.0 * np.pi * rng.uniform(0.8, 1.0) * tau + rng.uniform(0, 2 * np.pi)
    gait(p, phase, rng.uniform(16.0, 28.0), rng.uniform(38.0, 52.0), 0.0)
    for side, off in (("l", 0.0), ("r", np.pi)):
        amp = rng.uniform(0.0, 35.0)
        shift = rng.uniform(-1.2, 1.2)
        p.add(f"{side}_sh_flex", -amp * np.sin(phase + off + shift))
        p.add(f"{side}_elbow", rng.uniform(0.0, 70.0))
    p.look(25.0 * smooth_noise(rng, tau, 1.5), 12.0)
    rate = np.radians(rng.uniform(-30.0, 30.0)) * np.ones_like(tau) if rng.random() < 0.5 else np.zeros_like(tau)
    return p.a, rate, {}


WIDE_SEGMENTS = {"run": _run, "side_step": _side_step, "back_step": _back_step, "stairs": _stairs, "jump": _jump,
                 "hop": _hop, "kneel": _kneel, "crawl": _crawl, "lie": _lie, "throw": _throw, "punch": _punch,
                 "dance": _dance, "walk_asym": _walk_asym}
assert tuple(WIDE_SEGMENTS) == WIDE_KINDS
