"""Limb layers: arms and legs that move on their own clock, leaving the head trajectory (what the headset sees of the
body without its cameras) as it was."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from epfv2_zoo.body import EGOBODY3M_SKELETON
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset, generate_motion
from epfv2_zoo.data.synthetic.motion import ANGLE_NAMES
from epfv2_zoo.data.synthetic.motion_layers import ARM_RANGES, LayerConfig

WRISTS = [EGOBODY3M_SKELETON.joint_names.index(n) for n in ("b_l_wrist", "b_r_wrist")]
ANKLES = [EGOBODY3M_SKELETON.joint_names.index(n) for n in ("b_l_talocrural", "b_r_talocrural")]
ARMS_ONLY = LayerConfig(leg_probability=0.0)


def test_arm_layers_move_the_arms_and_leave_the_head_trajectory_exactly():
    for seed in range(4):
        plain, layered = generate_motion(seed, 120), generate_motion(seed, 120, layers=ARMS_ONLY)
        assert torch.equal(plain.world_from_head, layered.world_from_head)
        wrist_moved = (plain.joints_world[:, WRISTS] - layered.joints_world[:, WRISTS]).norm(dim=-1).amax()
        assert wrist_moved > 0.2, seed  # metres: the arms do something else


def test_leg_layers_move_a_leg_far_more_than_the_head():
    moved_ankle, head = [], []
    for seed in range(12):
        plain = generate_motion(seed, 150)
        layered = generate_motion(seed, 150, layers=LayerConfig(arm_probability=0.0, leg_probability=1.0))
        moved_ankle.append(float((plain.joints_world[:, ANKLES] - layered.joints_world[:, ANKLES]).norm(dim=-1).amax()))
        head.append(float((plain.world_from_head[:, :3, 3] - layered.world_from_head[:, :3, 3]).norm(dim=-1).amax()))
    assert max(moved_ankle) > 0.1  # some sequence stands still long enough for a leg layer
    assert max(head) < 0.1 and max(head) < 0.5 * max(moved_ankle)  # the support foot may shift: centimetres


def test_layered_motion_stays_in_range_deterministic_and_on_the_floor():
    a, b = generate_motion(5, 90, layers=LayerConfig()), generate_motion(5, 90, layers=LayerConfig())
    assert torch.equal(a.joints_world, b.joints_world)
    angles = a.joint_angles.numpy()
    for name, (low, high) in ARM_RANGES.items():
        for side in ("l", "r"):
            column = angles[:, ANGLE_NAMES.index(f"{side}_{name}")]
            assert column.min() > low - 60 and column.max() < high + 60  # blended with the activity, soft-clamped
    assert float(a.joints_world[..., 1].min()) > 0.0
    acc = (a.joints_world[2:] - 2 * a.joints_world[1:-1] + a.joints_world[:-2]).norm(dim=-1) * 30.0 ** 2
    assert float(acc.max()) < 250.0  # m/s^2: fast gestures, no jumps between frames


def test_layer_config_validates():
    with pytest.raises(ValueError, match="arm_probability"):
        LayerConfig(arm_probability=1.5)


def test_the_data_config_switches_the_layers_for_every_split():
    base = dict(image_size=(32, 48), clip_len=4, stride=4, sequence_length=8, train_sequences=1, test_sequences=1)
    plain = SyntheticEgoDataset(SyntheticConfig(**base), "test").clip_joints_headset(0)
    layered = SyntheticEgoDataset(SyntheticConfig(**base, limb_layers=True), "test").clip_joints_headset(0)
    assert not torch.allclose(plain, layered)
    assert np.allclose(plain[:, 0].numpy(), layered[:, 0].numpy(), atol=0.02)  # the head joint
