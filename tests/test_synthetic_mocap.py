"""Motion from files: the ASF/AMC reader against scipy, the 26-joint body written as ASF/AMC and read back,
retargeting onto a subject (constant bone lengths, on the floor, the pose kept), and mixing a folder of
files into the synthetic splits at a ratio."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from epfv2_zoo.body import EGOBODY3M_SKELETON, bone_lengths_of
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.data.synthetic.asf_amc import asf_amc_positions, load_asf_amc, parse_amc, parse_asf
from epfv2_zoo.data.synthetic.mocap import MotionLibrary, clip_motion, load_motion_file, retarget
from epfv2_zoo.data.synthetic.motion import foot_clearance, generate_motion
from epfv2_zoo.data.synthetic.subject import sample_subject

SK = EGOBODY3M_SKELETON
UNIT = 0.45  # CMU's length unit: file lengths are inches * 0.45
PER_METRE = UNIT / 0.0254

SMALL_ASF = """# a three-bone skeleton
:version 1.10
:name test
:units
  mass 1.0
  length 1.0
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name spine
     direction 0 1 0
     length 2
     axis 10 -20 30 XYZ
     dof rx ry rz
  end
  begin
     id 2
     name arm
     direction 1 0 0
     length 3
     axis 0 45 0 XYZ
     dof rz rx
  end
  begin
     id 3
     name fixed
     direction 0 0 1
     length 1
     axis 0 0 0 XYZ
  end
:hierarchy
  begin
    root spine
    spine arm fixed
  end
"""


def _rot(order: str, deg) -> np.ndarray:
    return Rotation.from_euler(order.lower(), deg, degrees=True).as_matrix()


def test_asf_amc_kinematics_match_scipy():
    rng = np.random.default_rng(0)
    skeleton = parse_asf(SMALL_ASF)
    assert skeleton.order == ["root", "spine", "arm", "fixed"]
    frames = rng.uniform(-60, 60, size=(3, 11))
    amc = ":FULLY-SPECIFIED\n:DEGREES\n" + "".join(
        f"{f + 1}\nroot {' '.join(map(str, r[:6]))}\nspine {' '.join(map(str, r[6:9]))}\narm {r[9]} {r[10]}\n"
        for f, r in enumerate(frames))
    seg = asf_amc_positions(skeleton, parse_amc(amc, skeleton))
    for f, r in enumerate(frames):
        root = _rot("xyz", r[3:6])
        c1 = _rot("xyz", [10, -20, 30])
        spine = root @ c1 @ _rot("xyz", r[6:9]) @ c1.T
        c2 = _rot("xyz", [0, 45, 0])
        arm = spine @ c2 @ _rot("zx", [r[9], r[10]]) @ c2.T
        spine_end = r[:3] + 2 * spine @ [0, 1, 0]
        np.testing.assert_allclose(seg["spine"][1][f], spine_end, atol=1e-9)
        np.testing.assert_allclose(seg["arm"][1][f], spine_end + 3 * arm @ [1, 0, 0], atol=1e-9)
        np.testing.assert_allclose(seg["fixed"][1][f], spine_end + spine @ [0, 0, 1], atol=1e-9)
        np.testing.assert_allclose(seg["arm"][0][f], spine_end, atol=1e-9)


def _bone_name(j: int) -> str:
    return "root" if j == SK.root else SK.joint_names[j]


def write_asf_amc(folder: Path, motion, stem: str = "01_01", axis_deg=(20.0, -30.0, 40.0)) -> tuple[Path, Path]:
    """The 26-joint body as an ASF (one bone per joint, ending at it; CMU units) and ``motion`` as its AMC.

    A bone's ASF rotation is the FK global rotation of its joint's parent, so its AMC values are the parent's
    local rotation (identity below the root bone, which carries the root's orientation), written in the bone's
    axis frame ``C`` (``C^-1 L C``) to exercise it."""
    scales = motion.bone_scales.double()
    offsets = SK.offsets_tensor(torch.float64) * scales[:, None]
    c = _rot("xyz", axis_deg)
    bones, hierarchy = [], {}
    for j in SK.topological_order()[1:]:
        length = float(offsets[j].norm())
        direction = (offsets[j] / length).tolist() if length > 0 else [0.0, 1.0, 0.0]
        bones.append(f"  begin\n     name {_bone_name(j)}\n     direction {' '.join(map(str, direction))}\n"
                     f"     length {length * PER_METRE:.10g}\n     axis {' '.join(map(str, axis_deg))} XYZ\n"
                     "     dof rx ry rz\n  end\n")
        hierarchy.setdefault(_bone_name(SK.parents[j]), []).append(_bone_name(j))
    asf = (":version 1.10\n:name ours\n:units\n  mass 1.0\n  length 0.45\n  angle deg\n:root\n"
           "   order TX TY TZ RX RY RZ\n   axis XYZ\n   position 0 0 0\n   orientation 0 0 0\n:bonedata\n"
           + "".join(bones) + ":hierarchy\n  begin\n"
           + "".join(f"    {p} {' '.join(k)}\n" for p, k in hierarchy.items()) + "  end\n")
    local = motion.local_rotations.double().numpy()
    root_rot = motion.global_rotations[:, SK.root].double().numpy()
    pelvis = motion.joints_world[:, SK.root].double().numpy() * PER_METRE
    lines = [":FULLY-SPECIFIED", ":DEGREES"]
    for f in range(motion.num_frames):
        lines.append(str(f + 1))
        rot = Rotation.from_matrix(root_rot[f]).as_euler("xyz", degrees=True)
        lines.append("root " + " ".join(f"{float(v):.10g}" for v in (*pelvis[f], *rot)))
        for j in SK.topological_order()[1:]:
            parent = SK.parents[j]
            m = np.eye(3) if parent == SK.root else c.T @ local[f, parent] @ c
            lines.append(f"{_bone_name(j)} " + " ".join(
                f"{float(v):.10g}" for v in Rotation.from_matrix(m).as_euler("xyz", degrees=True)))
    asf_path, amc_path = folder / f"{stem.split('_')[0]}.asf", folder / f"{stem}.amc"
    asf_path.write_text(asf)
    amc_path.write_text("\n".join(lines) + "\n")
    return asf_path, amc_path


IDENTITY_MAP = {n: _bone_name(j) for j, n in enumerate(SK.joint_names)}


@pytest.fixture(scope="module")
def walk():
    """A procedural motion with wide kinds (whole-body tilt included) and its subject."""
    subject = sample_subject(3)
    return subject, generate_motion(5, 60, subject, activities=("run", "kneel", "walk"))


def test_asf_amc_round_trip_and_resampling(tmp_path, walk):
    _, motion = walk
    asf, amc = write_asf_amc(tmp_path, motion)
    joints = load_asf_amc(asf, amc, IDENTITY_MAP, source_fps=30.0)
    assert joints.shape == (60, 26, 3)
    np.testing.assert_allclose(joints.numpy(), motion.joints_world.numpy(), atol=2e-4)
    half = load_asf_amc(asf, amc, IDENTITY_MAP, source_fps=60.0)  # 60 fps file played at 30: every other frame
    assert half.shape[0] == 30
    np.testing.assert_allclose(half.numpy(), motion.joints_world[::2].numpy(), atol=2e-4)


def test_retarget_keeps_pose_with_constant_bones_on_the_floor(walk):
    subject, motion = walk
    clip = retarget(motion.joints_world)
    assert clip.fit_error < 0.005
    other = sample_subject(11)
    out = clip_motion(clip, other, 50, np.random.default_rng(0))
    lengths = bone_lengths_of(SK, out.joints_world.double())
    expected = torch.tensor(SK.bone_lengths(), dtype=torch.float64) * other.bone_scales.double()
    np.testing.assert_allclose(lengths.numpy(), expected.expand_as(lengths).numpy(), atol=1e-4)
    assert float(out.joints_world[..., 1].min()) >= foot_clearance(other) - 0.01
    np.testing.assert_allclose(out.world_from_head[:, :3, 3].numpy(), out.joints_world[:, 0].numpy(), atol=1e-5)
    # The same subject: the pose relative to the pelvis is the file's, turned by one heading.
    same = clip_motion(clip, subject, 60, np.random.default_rng(1))
    a = (motion.joints_world - motion.joints_world[:, SK.root:SK.root + 1]).double().reshape(-1, 3)
    b = (same.joints_world - same.joints_world[:, SK.root:SK.root + 1]).double().reshape(-1, 3)
    u, _, vt = torch.linalg.svd(b.T @ a)
    rot = u @ vt
    assert float((b @ rot - a).norm(dim=-1).mean()) < 0.01


def test_short_clip_plays_back_and_forth(walk):
    _, motion = walk
    clip = retarget(motion.joints_world[:10])
    out = clip_motion(clip, walk[0], 25, np.random.default_rng(0))
    step = (out.joints_world[1:] - out.joints_world[:-1]).norm(dim=-1).max()
    assert out.num_frames == 25 and float(step) < 0.2  # no jump back to the first frame


def _mixed_folder(tmp_path: Path, walk) -> Path:
    subject, motion = walk
    folder = tmp_path / "mocap"
    folder.mkdir()
    write_asf_amc(folder, motion, "07_02")
    (folder / "joint_map.json").write_text(json.dumps({"asf": IDENTITY_MAP}))
    return folder


def _cfg(**kw) -> SyntheticConfig:
    base = dict(image_size=(32, 40), sequence_length=40, clip_len=8, stride=16, train_sequences=4, val_sequences=1,
                test_sequences=1, unlabeled_sequences=0, shifted_sequences=0, headset_b_train_sequences=0,
                headset_b_test_sequences=0, cache=False, amc_fps=30.0)
    return SyntheticConfig(**{**base, **kw})


def test_motion_dir_mixes_files_into_the_training_splits(tmp_path, walk):
    folder = _mixed_folder(tmp_path, walk)
    all_files = SyntheticEgoDataset(_cfg(motion_dir=str(folder), motion_ratio=1.0), "train")
    assert {name for i in range(4) for name in all_files._motion(i)[1].activity_names} == {"mocap"}
    test = SyntheticEgoDataset(_cfg(motion_dir=str(folder), motion_ratio=1.0), "test")
    assert "mocap" not in test._motion(0)[1].activity_names  # test stays procedural unless motion_splits says so
    half = SyntheticEgoDataset(_cfg(motion_dir=str(folder), motion_ratio=0.5, train_sequences=12), "train")
    from_files = sum(half._motion(i)[1].activity_names[0] == "mocap" for i in range(12))
    assert 2 <= from_files <= 10
    none = SyntheticEgoDataset(_cfg(motion_dir=str(folder), motion_ratio=0.0), "train")
    plain = SyntheticEgoDataset(_cfg(), "train")
    torch.testing.assert_close(none._motion(0)[1].joints_world, plain._motion(0)[1].joints_world)
    batch = all_files[0]
    assert batch.images.shape[:3] == (1, 8, 4) and torch.isfinite(batch.joints_headset).all()


def test_bvh_needs_a_joint_map_and_bad_maps_are_caught(tmp_path, walk):
    bvh = tmp_path / "a.bvh"
    bvh.write_text("HIERARCHY\n")
    with pytest.raises(ValueError, match="joint_map.json"):
        load_motion_file(bvh)
    folder = _mixed_folder(tmp_path, walk)
    (folder / "joint_map.json").write_text(json.dumps({"asf": dict(IDENTITY_MAP, b_head="b_l_transversetarsal")}))
    with pytest.raises(ValueError, match=r"\['b_head'\] come out .* check the joint map"):
        MotionLibrary(folder, amc_fps=30.0).clip(0)
    (folder / "07.asf").unlink()
    with pytest.raises(ValueError, match="no skeleton file"):
        load_motion_file(folder / "07_02.amc")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="no .bvh or .amc"):
        MotionLibrary(empty)
    with pytest.raises(ValueError, match="motion_ratio"):
        _cfg(motion_dir=str(folder), motion_ratio=1.5)


def test_asf_errors_name_the_problem():
    with pytest.raises(ValueError, match="missing the :hierarchy"):
        parse_asf(SMALL_ASF.split(":hierarchy")[0])
    with pytest.raises(ValueError, match="unknown bone 'leg'"):
        parse_asf(SMALL_ASF.replace("spine arm fixed", "spine arm fixed leg"))
    with pytest.raises(ValueError, match=r"\['arm', 'fixed'\] do not hang from the root"):
        parse_asf(SMALL_ASF.replace("    spine arm fixed\n", "    arm fixed\n    fixed arm\n"))
    skeleton = parse_asf(SMALL_ASF)
    with pytest.raises(ValueError, match="has 2 values, expected 3"):
        parse_amc("1\nroot 0 0 0 0 0 0\nspine 1 2\n", skeleton)
    with pytest.raises(ValueError, match="names bone 'tail'"):
        parse_amc("1\ntail 1 2 3\n", skeleton)
