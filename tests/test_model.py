"""The EPFv2 network: registry, variants, invariance, gradient flow, streaming, skeleton exactness, input checks."""

from __future__ import annotations

import math

import pytest
import torch

from epfv2_zoo import create_model, get_config, list_models
from epfv2_zoo.geometry.rig import CameraSpec, Rig
from epfv2_zoo.geometry.rotations import axis_angle_to_matrix
from epfv2_zoo.geometry.transforms import apply_transform, make_transform, yaw_rotation
from epfv2_zoo.models.config import EPFv2Config

SMALL = dict(image_size=(64, 96))


def looking_down_rig(num_views: int, height: int, width: int, channels: int = 1) -> Rig:
    """Pinhole cameras on a headset, tilted 45 degrees down, spread left to right (headset: x left, y up, z fwd)."""
    cams = []
    for i in range(num_views):
        yaw = (i - (num_views - 1) / 2) * 0.6
        fwd = torch.tensor([math.sin(yaw) * 0.7, -0.7, math.cos(yaw) * 0.7], dtype=torch.float64)
        fwd = fwd / fwd.norm()
        right = torch.linalg.cross(fwd, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
        right = right / right.norm()  # camera x (image right)
        down = torch.linalg.cross(fwd, right)  # camera y (image down) = z x x
        rot = torch.stack([right, down, fwd], dim=-1)
        pose = make_transform(rot, torch.tensor([0.05 * (i - (num_views - 1) / 2), 0.0, 0.05], dtype=torch.float64))
        f = width * 0.35
        cams.append(CameraSpec(name=f"cam{i}", model="pinhole",
                               params=[f, f, (width - 1) / 2, (height - 1) / 2, 0, 0, 0, 0, 0],
                               width=width, height=height, headset_from_camera=pose.tolist()))
    return Rig(name="test-rig", cameras=cams, channels=channels)


def random_poses(b: int, t: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    yaw = torch.cumsum(torch.randn(b, t, generator=g) * 0.05, dim=1)
    pitch = torch.randn(b, t, generator=g) * 0.1 - 0.2
    rot = yaw_rotation(yaw) @ axis_angle_to_matrix(torch.stack([pitch, torch.zeros_like(pitch), torch.zeros_like(pitch)], -1))
    pos = torch.cumsum(torch.randn(b, t, 3, generator=g) * 0.02, dim=1)
    pos[..., 1] += 1.6
    return make_transform(rot, pos)


def inputs_for(model, b: int = 2, t: int = 3, seed: int = 0):
    cfg = model.cfg
    h, w = cfg.image_size
    g = torch.Generator().manual_seed(seed)
    images = torch.rand(b, t, cfg.num_views, cfg.backbone.in_chans, h, w, generator=g)
    rig = looking_down_rig(cfg.num_views, h, w, cfg.backbone.in_chans).to_batch(b)
    return images, rig, random_poses(b, t, seed)


@pytest.fixture
def tiny():
    torch.manual_seed(0)
    return create_model("epfv2-tiny").eval()


def test_registry_lists_the_paper_models():
    names = set(list_models())
    for n in ["epfv2-r18", "epfv2-r50", "epfv2-mnv4s", "epfv2-dinov3-s", "epfv2-dinov3-b", "epfv2-dinov3-l",
              "epfv2-r18-sf", "epfv2-tiny"]:
        assert n in names
    with pytest.raises(ValueError, match="Did you mean 'epfv2-r18'"):
        get_config("epfv2-r81")


@pytest.mark.parametrize("name", ["epfv2-tiny", "epfv2-r18", "epfv2-mnv4s", "epfv2-r50", "epfv2-r18-sf"])
def test_registered_models_forward_backward(name):
    overrides = {} if name == "epfv2-tiny" else SMALL
    model = create_model(name, **overrides)
    images, rig, pose = inputs_for(model, b=1, t=2)
    if model.cfg.query.kind != "headset":
        pose = None
    out = model(images, rig, pose)
    j = model.num_joints
    assert out.proposal.shape == (1, 2, j, 3)
    assert out.joints_headset.shape == (1, 2, j, 3)
    assert out.cholesky.shape == (1, 2, j, 3, 3)
    assert out.proposal_2d.shape == (1, 2, model.cfg.num_views, j, 2)
    assert (out.joints_world is None) == (pose is None)
    loss = out.joints_headset.square().mean() + out.proposal.square().mean() + out.uncertainty.square().mean()
    loss.backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads if g is not None)
    assert sum(g is not None for g in grads) > 0.9 * len(grads)


def test_dinov3_small_builds_and_runs():
    model = create_model("epfv2-dinov3-s", **SMALL)
    images, rig, pose = inputs_for(model, b=1, t=1)
    out = model(images, rig, pose)
    assert out.joints_headset.shape == (1, 1, 26, 3)


@pytest.mark.large
@pytest.mark.parametrize("name", ["epfv2-dinov3-b", "epfv2-dinov3-l"])
def test_large_teachers_build(name):
    model = create_model(name, **SMALL)
    images, rig, pose = inputs_for(model, b=1, t=1)
    assert model(images, rig, pose).joints_headset.shape == (1, 1, 26, 3)


@pytest.mark.parametrize("overrides", [
    {"heads__refine": "kpt"},
    {"decoder__temporal": False},
    {"decoder__projection_condition": False},
    {"query__kind": "learned"},
    {"query__kind": "image"},
    {"heads__uncertainty": False},
    {"decoder__position_encoding": "learned"},
    {"decoder__value_position": True},
    {"query__identity_dim": 1},
])
def test_ablation_switches_run(overrides):
    model = create_model("epfv2-tiny", **overrides).eval()
    images, rig, pose = inputs_for(model)
    subject = torch.tensor([[1.7], [1.6]]) if model.cfg.query.identity_dim else None
    out = model(images, rig, pose, subject=subject)
    assert torch.isfinite(out.joints_headset).all()
    assert (out.cholesky is None) == (not model.cfg.heads.uncertainty)


def test_invariant_to_world_yaw_and_floor_position(tiny):
    images, rig, pose = inputs_for(tiny, b=2, t=4)
    move = make_transform(yaw_rotation(1.1), torch.tensor([3.0, 0.0, -2.0]))
    with torch.no_grad():
        a = tiny(images, rig, pose)
        b = tiny(images, rig, move @ pose)
    torch.testing.assert_close(a.joints_headset, b.joints_headset, atol=1e-5, rtol=0)
    torch.testing.assert_close(a.proposal, b.proposal, atol=1e-5, rtol=0)
    torch.testing.assert_close(a.cholesky, b.cholesky, atol=1e-5, rtol=0)
    # World-frame outputs move with the world.
    torch.testing.assert_close(apply_transform(move, a.joints_world), b.joints_world, atol=1e-4, rtol=0)


@pytest.mark.parametrize("refine", ["param", "kpt"])
def test_refinement_loss_reaches_the_proposal_stage(refine):
    model = create_model("epfv2-tiny", heads__refine=refine)
    # The refinement head's last layer starts at zero (rest pose / zero offsets); give it weights as training would.
    with torch.no_grad():
        model.refine_head.mlp.layers[-1].weight.normal_(0, 0.02)
    images, rig, pose = inputs_for(model)
    model(images, rig, pose).joints_headset.sum().backward()
    for name, p in model.named_parameters():
        if name.startswith(("proposal_layers", "camera_embedding_proposal", "query.")):
            assert p.grad is not None and p.grad.abs().sum() > 0, f"no gradient reaches {name}"
    # The proposal head is reached through the projected keypoints (and the offsets for kpt).
    assert model.proposal_head.mlp.layers[-1].weight.grad.abs().sum() > 0


def test_streaming_equals_batch_forward_beyond_the_window(tiny):
    assert tiny.cfg.decoder.window == 4
    t = 11
    images, rig, pose = inputs_for(tiny, b=2, t=t)
    with torch.no_grad():
        full = tiny(images, rig, pose)
    tracker = tiny.stream(rig, batch_size=2)
    for i in range(t):
        out = tracker.step(images[:, i], pose[:, i])
        torch.testing.assert_close(out.joints_headset, full.joints_headset[:, i], atol=1e-5, rtol=0)
        torch.testing.assert_close(out.cholesky, full.cholesky[:, i], atol=1e-5, rtol=0)
    tracker.reset()
    first = tracker.step(images[:, 3], pose[:, 3])
    with torch.no_grad():
        alone = tiny(images[:, 3:4], rig, pose[:, 3:4])
    torch.testing.assert_close(first.joints_headset, alone.joints_headset[:, 0], atol=1e-5, rtol=0)


def test_stream_accepts_a_single_rig_and_unbatched_frames(tiny):
    images, rig_b, pose = inputs_for(tiny, b=1, t=2)
    rig = looking_down_rig(2, *tiny.cfg.image_size)
    tracker = tiny.stream(rig)
    out = tracker.step(images[0, 0], pose[0, 0])
    assert out.joints_headset.shape == (1, 26, 3)
    assert tracker.frames_seen == 1


def test_stream_outputs_are_ordinary_tensors(tiny):
    # The eager step runs in inference mode; what it returns must still take in-place edits and enter autograd.
    images, _, pose = inputs_for(tiny, b=1, t=2)
    tracker = tiny.stream(looking_down_rig(2, *tiny.cfg.image_size))
    out = tracker.step(images[0, 0], pose[0, 0])
    assert not out.joints_headset.is_inference() and not out.cholesky.is_inference()
    out.joints_headset[..., 0] *= -1.0
    weight = torch.ones(3, requires_grad=True)
    (out.joints_world * weight).sum().backward()
    assert weight.grad is not None and torch.isfinite(weight.grad).all()
    second = tracker.step(images[0, 1], pose[0, 1])  # the state made in inference mode feeds the next step
    assert tracker.frames_seen == 2 and torch.isfinite(second.joints_headset).all()


def test_param_head_outputs_exact_skeletons(tiny):
    images, rig, pose = inputs_for(tiny)
    # Perturb the head so the prediction is not the rest pose.
    with torch.no_grad():
        for p in tiny.refine_head.parameters():
            p.add_(torch.randn_like(p) * 0.05)
        out = tiny(images, rig, pose)
    sk = tiny.skeleton
    rest = torch.tensor(sk.bone_lengths(), dtype=torch.float32)
    parents = torch.tensor(sk.parents)
    child = torch.arange(sk.num_joints)[parents >= 0]
    lengths = (out.joints_headset[..., child, :] - out.joints_headset[..., parents[child], :]).norm(dim=-1)
    expected = out.body_scales[..., child] * rest[child]
    torch.testing.assert_close(lengths, expected, atol=1e-5, rtol=1e-5)
    assert out.joint_rotations.shape == (2, 3, 26, 3, 3)


def test_config_round_trips_through_json(tmp_path):
    for name in list_models():
        cfg = get_config(name)
        assert EPFv2Config.from_dict(cfg.to_dict()) == cfg
        path = tmp_path / f"{name}.json"
        cfg.to_json(path)
        assert EPFv2Config.from_json(path) == cfg
    bad = get_config("epfv2-tiny").to_dict()
    bad["decoder"]["depth"] = 3
    with pytest.raises(ValueError, match="unknown keys"):
        EPFv2Config.from_dict(bad)
    bad = get_config("epfv2-tiny").to_dict()
    bad["heads"]["refine"] = "mesh"
    with pytest.raises(ValueError, match="not one of"):
        EPFv2Config.from_dict(bad)


def test_overrides_are_type_checked():
    assert get_config("epfv2-tiny", decoder__window=8).decoder.window == 8
    with pytest.raises(ValueError, match="unknown config field"):
        get_config("epfv2-tiny", decoder__depth=2)
    with pytest.raises(ValueError, match="expected an int"):
        get_config("epfv2-tiny", decoder__window="8")


def test_loading_weights_into_a_different_config_fails_loudly(tiny):
    other = create_model("epfv2-tiny", decoder__dim=64)
    with pytest.raises(RuntimeError, match="size mismatch"):
        other.load_state_dict(tiny.state_dict())


def test_input_validation_errors(tiny):
    images, rig, pose = inputs_for(tiny, b=2, t=3)
    with pytest.raises(ValueError, match="takes 2 views"):
        tiny(images[:, :, :1], rig, pose)
    with pytest.raises(ValueError, match="1-channel"):
        tiny(images.expand(-1, -1, -1, 3, -1, -1), rig, pose)
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        tiny(images[..., :32, :], rig, pose)
    bad = pose.clone()
    bad[0, 1, :3, :3] *= 2
    with pytest.raises(ValueError, match="not a rigid"):
        tiny(images, rig, bad)
    bad = pose.clone()
    bad[1, 0, 0, 3] = float("inf")
    with pytest.raises(ValueError, match="non-finite"):
        tiny(images, rig, bad)
    with pytest.raises(ValueError, match="headset pose"):
        tiny(images, rig, None)
    with pytest.raises(ValueError, match="world_from_headset must be"):
        tiny(images, rig, pose[:, :2])
    with pytest.raises(ValueError, match="max_frames"):
        long = images[:, :1].expand(-1, 65, -1, -1, -1, -1)
        tiny(long, rig, pose[:, :1].expand(-1, 65, -1, -1))
    with pytest.raises(ValueError, match="rig describes"):
        tiny(images, looking_down_rig(2, 64, 80).to_batch(1), pose)
    with pytest.raises(ValueError, match="non-finite"):
        nan_images = images.clone()
        nan_images[0, 0, 0, 0, 0, 0] = float("nan")
        tiny(nan_images, rig, pose)
    with pytest.raises(ValueError, match="images must be"):
        tiny(images[0], rig, pose)


def test_info_command_prints_parts_and_paper_figures(capsys):
    from epfv2_zoo.cli import main

    assert main(["info", "epfv2-tiny"]) == 0
    out = capsys.readouterr().out
    for word in ("backbone", "decoder", "heads", "FLOPs per frame", "830.00K", "82688"):
        assert word in out
