"""EgoPoseFormer v1 as a zoo architecture: the deformable stereo attention layer against the supplementary's table
(parameters, and FLOPs by the paper's counting), its sampling against direct indexing, the network's EPFv1 traits
(detached single-frame proposal, per-joint offsets), streaming, ONNX export, and clear errors for settings it cannot
honour."""

from __future__ import annotations

import pytest
import torch

from epfv2_zoo.cli import main
from epfv2_zoo.layers.deformable_stereo_attention import DeformableStereoAttention
from epfv2_zoo.models.attention_table import attention_rows
from epfv2_zoo.models.config import EPFv2Config
from epfv2_zoo.models.efficiency import count_parameters
from epfv2_zoo.models.registry import create_model, get_config
from epfv2_zoo.models.summary import PAPER_ATTENTION, dummy_inputs

#: The supplementary's table (1), C = 128, 4 heads, 16 points, V = 2: parameters of each learnable layer.
PAPER_PARAMS = {"sampling_offsets": 16_512, "attention_weights": 8_256, "value_proj": 16_512, "output_proj": 16_512,
                "fuse_mlp": 32_896, "norm": 256}


@pytest.fixture(scope="module")
def model():
    """epfv1-small with random weights everywhere (the offset head's zero-initialised last layer too, so the refined
    joints depend on the deformable attention)."""
    torch.manual_seed(0)
    m = create_model("epfv1-small").eval()
    with torch.no_grad():
        m.offset_head[-1].layers[-1].weight.normal_(0, 0.05)
        for layer in m.layers:
            layer.cross_attn.attention_weights.weight.normal_(0, 0.05)
    return m


def test_layer_parameters_equal_the_supplementary_table():
    layer = DeformableStereoAttention(dim=128, num_heads=4, num_views=2, num_points=16)
    assert {name: count_parameters(getattr(layer, name)) for name in PAPER_PARAMS} == PAPER_PARAMS
    assert count_parameters(layer) == sum(PAPER_PARAMS.values()) == 90_944
    assert {k: v[0] for k, v in PAPER_ATTENTION["epfv1"].items() if k != "total"} == PAPER_PARAMS


def test_attention_table_reproduces_the_papers_flop_counting():
    """The paper's rule (weight multiply-adds for one query and one image token per view) gives rows (1) and (3)
    exactly; row (2) scales only its output projection by the 16 queries, which the rule cannot give."""
    rows = {(r["module"][:3], r["layer"]): r for r in attention_rows()}
    for module in ("(1)", "(3)"):
        for (m, layer), row in rows.items():
            if m == module:
                assert row["FLOPs (paper's rule)"] == row["paper FLOPs"], (module, layer)
                assert row["params"] == row["paper params"], (module, layer)
    assert rows[("(1)", "total")]["FLOPs (paper's rule)"] == 147_456
    assert rows[("(3)", "total")]["FLOPs (paper's rule)"] == 131_072
    assert rows[("(2)", "out_proj")]["paper FLOPs"] == 16 * rows[("(2)", "out_proj")]["FLOPs (paper's rule)"]
    assert rows[("(2)", "q_proj")]["FLOPs (paper's rule)"] == rows[("(2)", "q_proj")]["paper FLOPs"]
    # measured on the built layers: 16 queries cost more than one
    assert rows[("(2)", "total")]["FLOPs measured"] > rows[("(3)", "total")]["FLOPs measured"] > 0


def _plain_layer(dim: int, views: int) -> DeformableStereoAttention:
    """A layer whose points all sit on the anchor, value/output projections the identity, fusion the view mean."""
    layer = DeformableStereoAttention(dim, num_heads=2, num_views=views, num_points=3)
    with torch.no_grad():
        layer.sampling_offsets.bias.zero_()
        for lin in (layer.value_proj, layer.output_proj):
            lin.weight.copy_(torch.eye(dim))
            lin.bias.zero_()
        layer.fuse_mlp.weight.copy_(torch.cat([torch.eye(dim)] * views, dim=1) / views)
        layer.fuse_mlp.bias.zero_()
    layer.norm = torch.nn.Identity()
    return layer


def test_sampling_at_pixel_centres_reads_the_feature_map():
    torch.manual_seed(1)
    dim, views, h, w = 8, 2, 5, 7
    layer = _plain_layer(dim, views)
    features = torch.randn(1, views, dim, h, w)
    cols, rows = torch.tensor([0, 3, 6]), torch.tensor([4, 2, 0])
    # pixel centre (i, j) of a w x h map in grid_sample(align_corners=False) coordinates
    anchor = torch.stack([(cols + 0.5) / w * 2 - 1, (rows + 0.5) / h * 2 - 1], -1)
    anchors = anchor[None, None].expand(1, views, 3, 2).clone()
    query = torch.zeros(1, 3, dim)
    out = layer(query, features, anchors)
    expected = features[0, :, :, rows, cols].mean(0).T  # (J, C), mean over views
    torch.testing.assert_close(out[0], expected)
    # a view whose anchor is invalid contributes nothing
    valid = torch.ones(1, views, 3, dtype=torch.bool)
    valid[0, 1] = False
    out = layer(query, features, anchors, valid)
    torch.testing.assert_close(out[0], features[0, 0, :, rows, cols].T / views)


def test_sampling_offsets_learn_through_grid_sample():
    torch.manual_seed(2)
    layer = DeformableStereoAttention(16, num_heads=2, num_views=2, num_points=4)
    out = layer(torch.randn(2, 5, 16), torch.randn(2, 2, 16, 6, 8), torch.rand(2, 2, 5, 2) * 2 - 1)
    out.square().sum().backward()
    assert layer.sampling_offsets.weight.grad.abs().sum() > 0 and layer.attention_weights.weight.grad.abs().sum() > 0


def test_bad_inputs_say_what_is_expected():
    layer = DeformableStereoAttention(16, num_heads=2, num_views=2, num_points=4)
    with pytest.raises(ValueError, match="anchors must be"):
        layer(torch.randn(1, 5, 16), torch.randn(1, 2, 16, 6, 8), torch.rand(1, 2, 4, 2))
    with pytest.raises(ValueError, match="features must be"):
        layer(torch.randn(1, 5, 16), torch.randn(1, 3, 16, 6, 8), torch.rand(1, 2, 5, 2))


def test_network_is_epfv1(model):
    images, rig, pose = dummy_inputs(model, batch=2, frames=3)
    images = torch.rand_like(images)
    out = model(images, rig, pose)
    assert out.joints_headset.shape == out.proposal.shape == (2, 3, 26, 3)
    assert out.joints_world.shape == (2, 3, 26, 3) and out.cholesky is None
    assert out.proposal_2d.shape == (2, 3, 4, 26, 2)
    assert (out.joints_headset - out.proposal).abs().max() > 1e-4  # the PRFormer refines
    # single frame: another frame's images do not change this frame's pose
    other = images.clone()
    other[:, 2] = torch.rand_like(other[:, 2])
    torch.testing.assert_close(model(other, rig, pose).joints_headset[:, :2], out.joints_headset[:, :2])
    # no gradient from the refinement into the proposal MLP (EPFv1's detached anchors)
    model.zero_grad()
    model(images, rig, pose).joints_headset.sum().backward()
    assert all(p.grad is None or p.grad.abs().max() == 0 for p in model.proposal_mlp.parameters())
    assert any(p.grad is not None and p.grad.abs().max() > 0 for p in model.layers.parameters())
    model.zero_grad()


def test_every_head_parameter_gets_a_gradient_from_the_objective(model):
    """The proposal and refined joints together reach every non-backbone parameter (no unused ones for DDP)."""
    images, rig, pose = dummy_inputs(model)
    model.zero_grad()
    out = model(torch.rand_like(images), rig, pose)
    (out.joints_headset.square().sum() + out.proposal.square().sum()).backward()
    missing = [n for n, p in model.named_parameters()
               if not n.startswith("backbone.") and (p.grad is None or not p.grad.abs().max() > 0)]
    model.zero_grad()
    assert missing == []


def test_untrained_offsets_start_at_the_proposal():
    model = create_model("epfv1-small").eval()
    images, rig, pose = dummy_inputs(model)
    out = model(torch.rand_like(images), rig, pose)
    torch.testing.assert_close(out.joints_headset, out.proposal)


def test_stream_equals_batch(model):
    images, rig, pose = dummy_inputs(model, batch=1, frames=3)
    images = torch.rand_like(images)
    batch = model(images, rig, pose).joints_headset
    tracker = model.stream(model.default_rig)
    steps = torch.stack([tracker.step(images[0, t], pose[0, t]).joints_headset[0] for t in range(3)])
    # the tracker runs on the model's default rig, the batch on the dummy pinhole rig: compare on one rig
    batch_default = model(images, model.default_rig.to_batch(1), pose).joints_headset[0]
    torch.testing.assert_close(steps, batch_default)
    assert tracker.frames_seen == 3 and not torch.allclose(batch[0], batch_default)


@pytest.mark.parametrize("mode", ["clip", "stream"])
def test_onnx_export_matches_eager(model, mode, tmp_path):
    from epfv2_zoo.export import check_export, export_onnx

    exported = export_onnx(model, tmp_path / f"epfv1_{mode}.onnx", mode, frames=2 if mode == "clip" else None)
    assert exported.output_names[:2] == ["joints_headset", "proposal"]  # no world joints: no headset-pose input
    report = check_export(model, exported, batch_size=2, frames=3)
    assert report.passed, report.summary()


def test_onnx_export_of_a_rig_mixing_camera_models(tmp_path):
    """The export wrappers' per-view projection reaches EPFv1 too (pinhole + Kannala-Brandt example rig)."""
    from epfv2_zoo.export import check_export, export_onnx
    from epfv2_zoo.geometry.rig import EXAMPLE_RIG_PATH, Rig

    torch.manual_seed(0)
    model = create_model("epfv1-small", num_views=2, image_size=(64, 80)).eval()
    rig = Rig.load(EXAMPLE_RIG_PATH).resized(80, 64)
    exported = export_onnx(model, tmp_path / "mixed.onnx", "clip", frames=1, rig=rig)
    assert exported.view_models == ("pinhole", "kannala_brandt")
    report = check_export(model, exported, batch_size=2)
    assert report.passed, report.summary()


@pytest.mark.parametrize("override, message", [
    ({"decoder__temporal": True}, "single-frame model"),
    ({"heads__uncertainty": True}, "no uncertainty head"),
    ({"heads__refine": "param"}, "predicts keypoints"),
    ({"query__kind": "headset"}, "takes images only"),
    ({"decoder__proposal_layers": 1}, "no EPFv2 proposal decoder"),
])
def test_settings_epfv1_cannot_honour_fail_clearly(override, message):
    with pytest.raises(ValueError, match=message):
        create_model("epfv1-small", **override)


def test_config_round_trips_and_sections_stay_with_their_architecture():
    cfg = get_config("epfv1-r18")
    assert EPFv2Config.from_dict(cfg.to_dict()) == cfg and cfg.architecture == "epfv1" and cfg.epfv1.num_points == 16
    with pytest.raises(ValueError, match="configure the baselines"):
        create_model("epfv2-tiny", epfv1=cfg.epfv1.__dict__)
    assert EPFv2Config.from_dict({k: v for k, v in get_config("epfv2-tiny").to_dict().items()
                                  if k not in ("architecture", "epfv1", "lstm")}).architecture == "epfv2"


def test_info_prints_the_layer_and_the_three_way_table(capsys):
    assert main(["info", "epfv1-small", "--no-flops"]) == 0
    out = capsys.readouterr().out
    assert "deformable stereo attention of one layer" in out and "EgoPoseFormer v1" in out
    assert "(1) EPFv1 deformable" in out and "147456" in out and "90944" in out and "(3) EPFv2, 1 query" in out
    assert main(["info", "--attention"]) == 0
    assert "622592" in capsys.readouterr().out
