"""EgoBody3M's LSTM model as a zoo architecture: causal per-frame keypoints from per-view latents and the headset-pose
token, streaming equal to the batch forward, LSTM FLOPs counted, `epfv2 info` beside the supplementary's pose-heads
rows, and clear errors for settings it cannot honour."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from epfv2_zoo.cli import main
from epfv2_zoo.models.config import EPFv2Config
from epfv2_zoo.models.efficiency import flops_per_call, lstm_flops
from epfv2_zoo.models.registry import create_model, get_config
from epfv2_zoo.models.summary import PAPER_POSE_HEADS, dummy_inputs


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return create_model("egobody3m-lstm-small").eval()


def _clip(model, frames: int = 4, batch: int = 2):
    images, rig, pose = dummy_inputs(model, batch=batch, frames=frames)
    torch.manual_seed(1)
    pose = pose.clone()
    pose[..., 0, 3] = torch.linspace(0, 0.3, frames)  # the headset moves: the query sees motion
    return torch.rand_like(images), rig, pose


def test_outputs_are_causal_keypoints(model):
    images, rig, pose = _clip(model)
    out = model(images, rig, pose)
    assert out.joints_headset.shape == (2, 4, 26, 3) and out.joints_world.shape == (2, 4, 26, 3)
    assert out.proposal is out.joints_headset and out.cholesky is None  # one stage, no uncertainty
    assert out.proposal_2d.shape == (2, 4, 4, 26, 2)
    later = images.clone()
    later[:, 3] = torch.rand_like(later[:, 3])
    changed = model(later, rig, pose).joints_headset
    torch.testing.assert_close(changed[:, :3], out.joints_headset[:, :3])  # the past does not see the future
    assert (changed[:, 3] - out.joints_headset[:, 3]).abs().max() > 1e-6  # the present sees its images
    earlier = images.clone()
    earlier[:, 0] = torch.rand_like(earlier[:, 0])
    assert (model(earlier, rig, pose).joints_headset[:, 3] - out.joints_headset[:, 3]).abs().max() > 1e-6  # memory


def test_every_head_parameter_gets_a_gradient(model):
    """No unused parameter (DDP would need find_unused_parameters); the backbone is left out: timm's test_resnet
    zero-initialises its residual branches' last norm, so their weights start without gradient."""
    images, rig, pose = _clip(model, frames=3, batch=1)
    model.zero_grad()
    model(images, rig, pose).joints_headset.square().sum().backward()
    missing = [n for n, p in model.named_parameters()
               if not n.startswith("backbone.") and (p.grad is None or not p.grad.abs().max() > 0)]
    model.zero_grad()
    assert missing == []


def test_stream_equals_batch(model):
    images, rig, pose = _clip(model, frames=5, batch=1)
    rig = model.default_rig.to_batch(1)
    batch = model(images, rig, pose).joints_headset[0]
    tracker = model.stream(model.default_rig)
    steps = torch.stack([tracker.step(images[0, t], pose[0, t]).joints_headset[0] for t in range(5)])
    torch.testing.assert_close(steps, batch, atol=1e-5, rtol=1e-5)
    tracker.reset()
    torch.testing.assert_close(tracker.step(images[0, 0], pose[0, 0]).joints_headset[0], batch[0], atol=1e-5,
                               rtol=1e-5)


@pytest.mark.parametrize("mode", ["clip", "stream"])
def test_onnx_export_matches_eager(model, mode, tmp_path):
    """The LSTM's hidden and cell states are the stream graph's state (batch first); fed back past 8 frames."""
    import numpy as np

    from epfv2_zoo.export import check_export, export_onnx
    from epfv2_zoo.runtime import OnnxTracker

    exported = export_onnx(model, tmp_path / f"lstm_{mode}.onnx", mode, frames=2 if mode == "clip" else None)
    for batch in (1, 3):  # the batch axis is dynamic, the LSTM's initial state included
        report = check_export(model, exported, batch_size=batch, frames=3 if mode == "clip" else 10)
        assert report.passed, report.summary()
    if mode == "stream":
        assert exported.state_pairs["next_lstm_cell"] == "lstm_cell" and "next_lstm_hidden" in report.max_abs_diff
        images, _, pose = _clip(model, frames=10, batch=1)
        tracker, runtime = model.stream(model.default_rig), OnnxTracker(exported.path)
        for t in range(10):
            ref = tracker.step(images[0, t], pose[0, t]).joints_headset[0].numpy()
            out = runtime.step(images[0, t].numpy(), pose[0, t].numpy())
            np.testing.assert_allclose(out.joints_headset[0], ref, atol=1e-4)
        assert runtime.state["lstm_hidden"].shape == (1, model.lstm.num_layers, model.lstm.hidden_size)
        assert "params" not in runtime.inputs  # no calibration input: the rig is unused
        with pytest.raises(ValueError, match="does not read a rig"):
            OnnxTracker(exported.path, rig={})


def test_lstm_flops_are_counted():
    lstm = nn.LSTM(10, 20, num_layers=2, batch_first=True)
    assert lstm_flops(lstm, steps=5, batch=3) == 2 * 4 * 20 * ((10 + 20) + (20 + 20)) * 5 * 3
    assert flops_per_call(lstm, torch.zeros(3, 5, 10)) == lstm_flops(lstm, 5, 3)  # torch's counter alone sees 0


def test_needs_the_headset_pose_with_its_headset_query(model):
    images, rig, _ = _clip(model)
    with pytest.raises(ValueError, match="world_from_headset"):
        model(images, rig)
    images_only = create_model("egobody3m-lstm-small", query__kind="image").eval()
    assert images_only(images, rig).joints_world is None


@pytest.mark.parametrize("override, message", [
    ({"heads__uncertainty": True}, "no uncertainty head"),
    ({"decoder__refine_layers": 1}, "no transformer layers"),
    ({"heads__refine": "param"}, "predicts keypoints"),
])
def test_settings_it_cannot_honour_fail_clearly(override, message):
    with pytest.raises(ValueError, match=message):
        create_model("egobody3m-lstm-small", **override)


def test_config_round_trips():
    cfg = get_config("egobody3m-lstm-r18")
    assert EPFv2Config.from_dict(cfg.to_dict()) == cfg and cfg.lstm.hidden_dim == 512


def test_info_shows_the_pose_heads_beside_the_papers(capsys):
    assert main(["info", "egobody3m-lstm-small"]) == 0
    out = capsys.readouterr().out
    assert "EgoBody3M LSTM" in out and "pose heads (all but the backbone)" in out
    for paper in PAPER_POSE_HEADS.values():  # 14.96M / 39.76G and EPFv2's 0.83M / 10.52G
        assert f"{paper['params'] / 1e6:.2f}M" in out.replace("830.00K", "0.83M") and f"{paper['flops'] / 1e9:.2f}G" in out
    assert "epfv2 (same backbone and input)" in out
