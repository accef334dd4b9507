"""Synthetic rigs: camera axes, orientation, sizes, headset B and how it is worn, and per-camera joint coverage vs
EgoBody3M."""

from __future__ import annotations

import math

import pytest
import torch

from epfv2_zoo.data.synthetic import (EGOBODY3M_MOUNT, HEADSET_B_MOUNT, HeadsetMount, default_rig, generate_motion,
                                      get_mount, get_rig, head_from_headset, headset_b_rig, headset_pose)
from epfv2_zoo.data.synthetic import SyntheticConfig
from epfv2_zoo.geometry import named_rigs
from epfv2_zoo.geometry.named_rigs import _FRONT, camera_pose
from epfv2_zoo.geometry.rig import project_to_views
from epfv2_zoo.geometry.transforms import apply_transform, check_rigid, invert_transform
from epfv2_zoo.models import registry

#: Real EgoBody3M sample coverage (fraction of the 26 joints inside the image, depth > 0).
REAL_COVERAGE = {"cam0": 0.75, "cam1": 0.28, "cam2": 0.31, "cam3": 0.77}
#: The size the rigs are built at here (a rig has no default size; its field of view does not depend on it).
SIZE = (96, 120)


def test_default_rig_layout():
    rig = default_rig(SIZE)
    assert rig.num_views == 4 and rig.camera_names == ("cam0", "cam1", "cam2", "cam3")
    assert {c.model for c in rig.cameras} == {"double_sphere"}
    assert all((c.height, c.width) == (96, 120) for c in rig.cameras) and rig.channels == 1
    big = default_rig((256, 320))
    assert all((c.height, c.width) == (256, 320) for c in big.cameras)
    # Same field of view at any size: the focal length scales with the width.
    assert math.isclose(big.cameras[0].params[0] / rig.cameras[0].params[0], 320 / 120, rel_tol=1e-9)
    assert default_rig(SIZE, channels=3).channels == 3


def test_camera_axes_point_where_expected():
    rig = default_rig(SIZE)
    for cam in rig.cameras:
        pose = cam.headset_from_camera_tensor()
        check_rigid(pose)
        assert torch.det(pose[:3, :3]) > 0.999
        z = pose[:3, 2]
        assert z[1] < -0.1, f"{cam.name} should look down"
    z = {c.name: c.headset_from_camera_tensor()[:3, 2] for c in rig.cameras}
    assert z["cam0"][0] > 0.5 and z["cam3"][0] < -0.5, "side cameras look to the left (+x) / right (-x)"
    assert z["cam1"][2] > 0.5 and z["cam2"][2] > 0.5, "front cameras look forward"
    assert z["cam0"][1] < z["cam1"][1], "side cameras look further down than front cameras"
    pos = {c.name: c.headset_from_camera_tensor()[:3, 3] for c in rig.cameras}
    assert pos["cam0"][0] > 0 > pos["cam3"][0]


def test_point_ahead_and_below_projects_to_bottom_centre_of_front_camera():
    # A pinhole-like check on camera_pose alone: forward camera (yaw 0) pitched down 30 degrees.
    pose = torch.tensor(camera_pose((0.0, 0.0, 0.0), 0.0, 30.0), dtype=torch.float64)
    point = torch.tensor([[0.0, -1.0, 1.0]], dtype=torch.float64)  # ahead and 45 degrees below
    cam = apply_transform(invert_transform(pose), point)[0]
    assert abs(cam[0]) < 1e-9 and cam[1] > 0 and cam[2] > 0  # centred, below the axis (y down), in front
    # Through the real front camera: a point further down than its axis along its azimuth.
    rig = default_rig(SIZE)
    spec = rig.cameras[1]
    yaw, pitch = math.radians(_FRONT["yaw"]), math.radians(_FRONT["pitch"] + 60.0)
    origin = spec.headset_from_camera_tensor(torch.float32)[:3, 3]
    p = origin + torch.tensor([math.sin(yaw) * math.cos(pitch), -math.sin(pitch), math.cos(yaw) * math.cos(pitch)])
    px, valid = project_to_views(rig.to_batch(1), p.reshape(1, 1, 3))
    u, v = px[0, 1, 0].tolist()
    assert bool(valid[0, 1, 0])
    assert abs(u - (spec.width - 1) / 2) < 1.0 and v > 0.75 * spec.height


def test_headset_b_is_a_different_rig():
    a, b = default_rig(SIZE), headset_b_rig(SIZE)
    assert b.num_views == 3 and b.num_views != a.num_views
    assert {c.model for c in b.cameras} == {"kannala_brandt"}
    assert get_rig("headset-b", SIZE) == b and get_rig("default", SIZE) == a
    with pytest.raises(ValueError, match="unknown synthetic rig"):
        get_rig("nope", SIZE)
    with pytest.raises(ValueError, match="image_size"):
        default_rig((4, 4))


def test_a_rig_has_no_default_size():
    """The size is the model's input size, always stated (issue 29): no builder has a default of its own."""
    assert not hasattr(named_rigs, "DEFAULT_IMAGE_SIZE")
    for build in (default_rig, headset_b_rig):
        with pytest.raises(TypeError):
            build()
    with pytest.raises(TypeError):
        get_rig("default")
    assert all((c.height, c.width) == (64, 80) for c in get_rig("default", (64, 80), 3).cameras)


def test_one_name_per_rig_and_the_short_names_are_aliases():
    for alias, name in named_rigs.RIG_ALIASES.items():
        assert get_rig(name, (64, 80)).name == name and get_rig(alias, (64, 80)) == get_rig(name, (64, 80))
        assert get_mount(alias) == get_mount(name)
        assert set(named_rigs.VIEW_PREFERENCE[name]) == set(get_rig(name, (64, 80)).camera_names)
    assert named_rigs.RIG_NAMES == ("synthetic_egobody3m", "synthetic_headset_b")
    assert SyntheticConfig().rig == named_rigs.EGOBODY3M_LIKE_RIG  # configs default to the one name
    assert not hasattr(registry, "VIEW_PREFERENCE")  # rig facts live beside the rigs


def test_headset_mounts():
    """head_from_headset is rigid, the default one is level at HEADSET_OFFSET_IN_HEAD, and a positive pitch turns the
    headset's forward axis down (towards the head's -y)."""
    level = head_from_headset(torch.float64)
    check_rigid(level, "level")
    torch.testing.assert_close(level[:3, :3], torch.eye(3, dtype=torch.float64))
    torch.testing.assert_close(level[:3, 3], torch.tensor([0.0, 0.08, 0.065], dtype=torch.float64))
    tilted = head_from_headset(torch.float64, HEADSET_B_MOUNT)
    check_rigid(tilted, "tilted")
    forward = tilted[:3, 2]
    assert forward[1] < 0 and math.isclose(math.degrees(math.asin(-float(forward[1]))), HEADSET_B_MOUNT.pitch_deg,
                                           abs_tol=1e-9)
    torch.testing.assert_close(tilted[:3, 3], torch.tensor(HEADSET_B_MOUNT.offset_in_head, dtype=torch.float64))
    assert get_mount("default") == EGOBODY3M_MOUNT and get_mount("headset-b") == HEADSET_B_MOUNT
    with pytest.raises(ValueError, match="unknown synthetic rig"):
        get_mount("nope")
    with pytest.raises(ValueError, match="pitch_deg"):
        HeadsetMount(pitch_deg=95.0)


def test_headset_b_worn_as_its_mount_still_sees_the_body():
    """Headset B on its own mount (lower, tilted down) keeps every camera useful and sees the legs well."""
    coverage, _, vis = _coverage(headset_b_rig(SIZE), mount=HEADSET_B_MOUNT)
    print("\nheadset-B coverage per camera:", {n: round(float(c), 3) for n, c in zip(headset_b_rig(SIZE).camera_names, coverage)})
    assert float(coverage.min()) > 0.2
    per_joint = vis.float().mean(0)  # (V, J)
    assert float(per_joint[:, [15, 21]].max(0).values.min()) > 0.8  # each knee is seen by some camera


def _coverage(rig, seeds=range(6), frames=120, mount=EGOBODY3M_MOUNT):
    vis = []
    behind = []
    batch = rig.to_batch(1)
    cam_from_headset = invert_transform(batch.headset_from_camera[0])  # (V, 4, 4)
    for seed in seeds:
        m = generate_motion(seed, frames)
        joints = apply_transform(invert_transform(headset_pose(m.world_from_head, mount)), m.joints_world)
        vis.append(project_to_views(batch, joints[None])[1][0])
        z = apply_transform(cam_from_headset[None], joints[:, None])[..., 2]  # (T, V, J)
        behind.append(z < 0)
    vis, behind = torch.cat(vis), torch.cat(behind)
    return vis.float().mean((0, 2)), behind.float().mean((0, 2)), vis


def test_per_camera_coverage_resembles_egobody3m():
    rig = default_rig(SIZE)
    coverage, behind, vis = _coverage(rig)
    print("\nsynthetic coverage per camera:", {n: round(float(c), 3) for n, c in zip(rig.camera_names, coverage)})
    print("EgoBody3M sample coverage:    ", REAL_COVERAGE)
    print("fraction behind each camera:  ", {n: round(float(c), 3) for n, c in zip(rig.camera_names, behind)})
    for name, c in zip(rig.camera_names, coverage.tolist()):
        assert abs(c - REAL_COVERAGE[name]) < 0.12, f"{name}: coverage {c:.2f} vs real {REAL_COVERAGE[name]}"
    # "About 40 % of the joints are behind the front cameras" in the real sample.
    assert 0.3 < float(behind[1]) < 0.55 and 0.3 < float(behind[2]) < 0.55
    # Side cameras see their own arm (wrist 4 = left, 8 = right) more than the other one.
    per_joint = vis.float().mean(0)  # (V, J)
    assert per_joint[0, 4] > per_joint[0, 8] and per_joint[3, 8] > per_joint[3, 4]
    # Both side cameras see both legs (knees 15, 21) most of the time.
    assert float(per_joint[[0, 3]][:, [15, 21]].min()) > 0.8
