"""Limb layers: arm and leg motion drawn independently of the activity schedule, so the headset does not announce it.

In the activity segments of :mod:`epfv2_zoo.data.synthetic.motion` every limb moves with its activity (a walk swings
the arms, a reach looks up), so a model can tell most of the body from how the head moves and ignore its cameras.
A layer replaces a limb's angles, over stretches of time drawn on their own clock, with key poses drawn uniformly from
the limb's working range:

* **arms** (each side on its own, sometimes mirrored): clavicle, shoulder (flexion, abduction, horizontal, twist),
  elbow and wrist, over any activity, walking included. Arm joints are FK children of the upper spine and no part of
  the head's chain, and the foot lock reads only the feet, so an arm layer leaves the head trajectory unchanged.
* **legs** (one leg at a time, the other keeps standing): hip flexion, abduction, rotation and knee, only while the
  activity is a standing one (:data:`STANDING_KINDS`): a knee raise, a kick out, a leg swung to the side. The body
  keeps standing on the other foot: the head moves by a few centimetres at most (the foot lock may shift the
  support between the feet).

The layer weight of a limb rises and falls smoothly (``_RISE`` s) between stretches with and without a layer; every
curve is C1, like the activity curves it is blended with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.ndimage import gaussian_filter1d

from epfv2_zoo.data.synthetic.poses import ramp

#: Angles an arm layer drives, each with its key-pose range (degrees, the conventions of ``motion.ANGLE_NAMES``).
ARM_RANGES = {"clav_elev": (0.0, 15.0), "sh_flex": (-20.0, 130.0), "sh_abd": (0.0, 90.0), "sh_horiz": (-10.0, 80.0),
              "sh_twist": (-40.0, 40.0), "elbow": (0.0, 135.0), "wrist": (-40.0, 40.0)}
#: Angles a leg layer drives, each with its key-pose range (hip flexion relative to the vertical).
LEG_RANGES = {"hip_flex": (-10.0, 85.0), "hip_abd": (-5.0, 35.0), "hip_rot": (-20.0, 20.0), "knee": (5.0, 110.0)}
#: Activities during which a leg layer may run: the body stands on both feet, its legs otherwise near rest.
STANDING_KINDS = ("idle", "gesture", "look")
_RISE = 0.35            # s: ramp of a layer's weight between off and on
_KEY_SECONDS = (0.6, 1.6)    # s: spacing of a layer's key poses
_ON_SECONDS = (1.0, 4.0)     # s: length of one stretch with a layer
_OFF_SECONDS = (0.5, 2.5)    # s: ... and without one


@dataclass(frozen=True)
class LayerConfig:
    """How often the limb layers run.

    Attributes:
        arm_probability: the chance that a stretch of an arm's clock carries a layer (per arm).
        mirror_probability: the chance that the right arm mirrors the left one's layer (both arms doing one gesture).
        leg_probability: the chance that a stretch of the legs' clock carries a leg layer (while standing).
    """

    arm_probability: float = 0.7
    mirror_probability: float = 0.25
    leg_probability: float = 0.5

    def __post_init__(self) -> None:
        for name in ("arm_probability", "mirror_probability", "leg_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")


def _on_weight(rng: np.random.Generator, t: np.ndarray, probability: float) -> tuple[np.ndarray, list[tuple]]:
    """A smooth 0..1 weight over times ``t`` (s): alternating stretches, each on with ``probability``.

    Returns the weight ``(n,)`` and the on-stretches ``[(start s, stop s)]``."""
    weight = np.zeros_like(t)
    stretches, start = [], float(t[0]) - rng.uniform(0.0, _ON_SECONDS[1])
    on = rng.random() < probability
    while start < t[-1]:
        length = rng.uniform(*(_ON_SECONDS if on else _OFF_SECONDS))
        if on:
            stop = start + length
            weight = np.maximum(weight, ramp((t - start) / _RISE) * ramp((stop - t) / _RISE))
            stretches.append((start, stop))
        start += length
        on = rng.random() < probability
    return weight, stretches


def _key_curves(rng: np.random.Generator, t: np.ndarray, ranges: dict[str, tuple[float, float]]
                ) -> dict[str, np.ndarray]:
    """Monotone-piecewise curves (no overshoot past the keys) through key poses drawn uniformly from ``ranges``."""
    keys = [float(t[0]) - 1.0]
    while keys[-1] < t[-1] + 1.0:
        keys.append(keys[-1] + rng.uniform(*_KEY_SECONDS))
    keys = np.array(keys)
    return {name: PchipInterpolator(keys, rng.uniform(low, high, size=len(keys)))(t)
            for name, (low, high) in ranges.items()}


def add_limb_layers(rng: np.random.Generator, angles: np.ndarray, index: dict[str, int], standing: np.ndarray,
                    fps: float, config: LayerConfig = LayerConfig()) -> np.ndarray:
    """Blend arm and leg layers into anatomical angles (module docstring).

    Args:
        rng: the motion's generator (the layers are drawn after its activity schedule).
        angles: ``(T, P)`` cross-faded anatomical angles (degrees).
        index: the column of each angle name in ``angles`` (``poses.IDX``: ``"l_sh_flex"`` -> column).
        standing: ``(T,)`` bool, frames whose dominant activity is one of :data:`STANDING_KINDS`.
        fps: frames per second.
        config: how often the layers run.

    Returns:
        ``(T, P)`` angles with the layers blended in (a new array).
    """
    out = angles.copy()
    t = np.arange(angles.shape[0], dtype=np.float64) / fps
    left_curves = None
    for side in ("l", "r"):
        weight, _ = _on_weight(rng, t, config.arm_probability)
        if side == "r" and left_curves is not None and rng.random() < config.mirror_probability:
            curves, weight = left_curves  # angles are mirror-symmetric: the same values mirror the gesture
        else:
            curves = _key_curves(rng, t, ARM_RANGES)
        if side == "l":
            left_curves = (curves, weight)
        for name, curve in curves.items():
            i = index[f"{side}_{name}"]
            out[:, i] = (1.0 - weight) * out[:, i] + weight * curve
    # A leg layer runs only where the activity stands still; the gate's own smoothing keeps the weight C1.
    gate = np.clip(gaussian_filter1d(standing.astype(np.float64), sigma=0.25 * fps, mode="nearest"), 0.0, 1.0)
    gate = ramp((gate - 0.5) / 0.5)
    _, stretches = _on_weight(rng, t, config.leg_probability)
    for start, stop in stretches:  # one leg per stretch, the other keeps standing
        side = "l" if rng.random() < 0.5 else "r"
        weight = gate * ramp((t - start) / _RISE) * ramp((stop - t) / _RISE)
        for name, curve in _key_curves(rng, t, LEG_RANGES).items():
            i = index[f"{side}_{name}"]
            out[:, i] = (1.0 - weight) * out[:, i] + weight * curve
    return out
