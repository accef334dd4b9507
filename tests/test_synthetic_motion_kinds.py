"""The wider motion repertoire: every kind keeps constant bones, joint limits, the floor and smooth motion, and does
what its name says (per-kind checks in the style of tests/test_synthetic_motion.py); the classic default is
unchanged."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from epfv2_zoo.body import EGOBODY3M_SKELETON, bone_lengths_of, forward_kinematics
from epfv2_zoo.data.synthetic.motion import ACTIVITIES, ANGLE_LIMITS, ANGLE_NAMES, all_kinds, generate_motion
from epfv2_zoo.data.synthetic.motion_kinds import WIDE_KINDS

FEET = [16, 17, 18, 19, 22, 23, 24, 25]
HEAD, PELVIS, L_WRIST, R_WRIST, R_KNEE, L_KNEE = 0, 10, 4, 8, 15, 21
SEEDS = range(3)


@pytest.fixture(scope="module")
def kinds():
    return {k: [generate_motion(seed, 150, activities=[k]) for seed in SEEDS] for k in WIDE_KINDS}


def _speed(m, joint):  # m/s, horizontal
    p = m.joints_world[:, joint]
    return (p[1:, [0, 2]] - p[:-1, [0, 2]]).norm(dim=-1) * 30.0


def test_the_catalogue_lists_every_kind_once():
    assert all_kinds()[:len(ACTIVITIES)] == ACTIVITIES and len(set(all_kinds())) == len(ACTIVITIES) + 13
    assert {"run", "side_step", "back_step", "stairs", "jump", "hop", "kneel", "crawl", "lie", "throw", "punch",
            "dance", "walk_asym"} == set(WIDE_KINDS)


@pytest.mark.parametrize("kind", WIDE_KINDS)
def test_every_kind_is_a_plausible_body(kinds, kind):
    low = torch.tensor([ANGLE_LIMITS[n][0] for n in ANGLE_NAMES])
    high = torch.tensor([ANGLE_LIMITS[n][1] for n in ANGLE_NAMES])
    for m in kinds[kind]:
        j = m.joints_world.double()
        lengths = bone_lengths_of(EGOBODY3M_SKELETON, j)
        assert float(lengths.std(0).max()) < 1e-5, "bone lengths change"
        assert bool((m.joint_angles >= low).all()) and bool((m.joint_angles <= high).all())
        assert float(j[..., 1].min()) > 0.01, "a joint went through the floor"
        vel = (j[1:] - j[:-1]).norm(dim=-1)
        acc = (j[2:] - 2 * j[1:-1] + j[:-2]).norm(dim=-1)
        assert float(vel.max()) < 0.45, "faster than 13.5 m/s"
        assert float(acc.max()) < 0.45 and float(acc.quantile(0.95)) < 0.1
        assert set(m.activity_names) == {kind}


def test_mixed_kinds_blend_without_teleporting():
    for seed in range(4):
        m = generate_motion(seed, 300, activities=all_kinds())
        j = m.joints_world.double()
        assert float((j[1:] - j[:-1]).norm(dim=-1).max()) < 0.45
        assert float(j[..., 1].min()) > 0.01 and len(set(m.activity_names)) >= 3


def test_run_is_fast_with_flight(kinds):
    for m in kinds["run"]:
        assert float(_speed(m, PELVIS).mean()) > 1.5
    flights = [float(m.joints_world[:, FEET, 1].min(1).values.max()) for m in kinds["run"]]
    assert max(flights) > 0.06, "both feet never leave the floor"


def test_side_and_back_steps_move_sideways_and_backwards(kinds):
    for kind, axis, sign in (("side_step", 0, None), ("back_step", 2, -1.0)):
        moved = []
        for m in kinds[kind]:
            heading = m.world_from_root[0, :3, :3].double()  # the body's axes at the start (x left, z forward)
            d = heading.T @ (m.joints_world[-1, PELVIS] - m.joints_world[0, PELVIS]).double()
            moved.append(float(d[axis]) if sign is None else sign * float(d[axis]))
            assert abs(float(d[axis])) > abs(float(d[2 - axis])), (kind, d)
        assert max(abs(x) for x in moved) > 0.3 and (sign is None or min(moved) > 0.2), (kind, moved)


def test_stairs_raise_the_knees(kinds):
    for m in kinds["stairs"]:
        hip = m.joint_angles[:, ANGLE_NAMES.index("l_hip_flex")]
        assert float(hip.max() - hip.min()) > 40.0


def test_jumps_and_hops_leave_the_floor(kinds):
    assert max(float(m.joints_world[:, FEET, 1].min(1).values.max()) for m in kinds["jump"]) > 0.12
    for m in kinds["hop"]:
        feet = m.joints_world[:, FEET, 1]
        assert float((feet.max(1).values > 0.15).float().mean()) > 0.5, "the raised leg"
        assert float(feet.min(1).values.max()) > 0.06, "the hop"


def test_kneel_crawl_and_lie_go_down_to_the_floor(kinds):
    knees = [L_KNEE, R_KNEE]
    assert all(float(m.joints_world[:, knees, 1].min()) < 0.08 for m in kinds["kneel"])
    for m in kinds["crawl"]:
        j = m.joints_world
        low = (j[:, HEAD, 1] < 0.85) & (j[:, [L_WRIST, R_WRIST], 1].min(1).values < 0.12) & \
            (j[:, knees, 1].min(1).values < 0.1)
        assert int(low.sum()) > 15, "never on hands and knees"
    for m in kinds["lie"]:
        assert float(m.joints_world[:, HEAD, 1].min()) < 0.35 and float(m.joints_world[:, PELVIS, 1].min()) < 0.35


def test_arms_throw_punch_and_dance(kinds):
    wrist = [L_WRIST, R_WRIST]
    for m in kinds["throw"]:
        v = (m.joints_world[1:, wrist] - m.joints_world[:-1, wrist]).norm(dim=-1) * 30.0
        assert float(v.max()) > 5.0
    for m in kinds["punch"]:
        v = (m.joints_world[1:, wrist] - m.joints_world[:-1, wrist]).norm(dim=-1) * 30.0
        assert float(v.max()) > 2.0
    for m in kinds["dance"]:
        for side in ("l", "r"):
            abd = m.joint_angles[:, ANGLE_NAMES.index(f"{side}_sh_abd")]
            assert float(abd.max() - abd.min()) > 40.0
    swings = []
    for m in kinds["walk_asym"]:
        l, r = (m.joint_angles[:, ANGLE_NAMES.index(f"{s}_sh_flex")] for s in ("l", "r"))
        swings.append(abs(float(l.std() - r.std())))
        assert float(_speed(m, PELVIS).mean()) > 0.5
    assert max(swings) > 3.0, "the two arms swing alike"


def test_the_classic_default_is_what_the_bundled_weights_saw():
    m = generate_motion(0, 60)
    assert set(m.activity_names) <= set(ACTIVITIES)
    assert torch.equal(generate_motion(0, 60).joints_world, generate_motion(0, 60, activities=ACTIVITIES).joints_world)
    np.testing.assert_equal(m.activity.numpy() < len(ACTIVITIES), True)


@pytest.mark.parametrize("kind", ["lie", "crawl", "walk"])
def test_fk_of_the_motion_reproduces_its_joints(kinds, kind):
    """local_rotations + world_from_root are the FK inputs of joints_world (the tilt lives in the root transform)."""
    m = kinds[kind][0] if kind in kinds else generate_motion(0, 60)
    fk = forward_kinematics(EGOBODY3M_SKELETON, m.local_rotations.double(), m.bone_scales.double(),
                            m.world_from_root.double())
    np.testing.assert_allclose(fk.positions.numpy(), m.joints_world.double().numpy(), atol=1e-4)
    np.testing.assert_allclose(fk.global_rotations.numpy(), m.global_rotations.double().numpy(), atol=1e-4)
