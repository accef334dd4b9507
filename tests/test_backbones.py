"""Contract tests of the backbone registry, FeatureProjection and the efficiency utilities.

Every registered backbone except the large DINOv3 ViTs is built with random weights (never downloads)
and checked against the Backbone contract; the large ones only under ``-m large``.
"""

from __future__ import annotations

import dataclasses
import json

import pytest
import timm
import torch
from torch import nn

from epfv2_zoo.models.backbones import (
    BackboneConfig,
    FeatureProjection,
    build_backbone,
    get_backbone_spec,
    list_backbones,
    register_backbone,
)
from epfv2_zoo.models.efficiency import (
    count_parameters,
    flops_per_call,
    format_count,
    format_table,
    parameters_by_part,
)

ALL = list_backbones(include_test=True)
SMALL = [n for n in ALL if not get_backbone_spec(n).large]
LARGE = [n for n in ALL if get_backbone_spec(n).large]


def _images(n: int, c: int, h: int = 64, w: int = 96, seed: int = 0) -> torch.Tensor:
    return torch.rand(n, c, h, w, generator=torch.Generator().manual_seed(seed))


# ----------------------------------------------------------------------------------------- registry


def test_registry_names() -> None:
    expected = {
        "resnet18",
        "resnet50",
        "mobilenetv4_conv_small",
        "vit_small_patch16_dinov3",
        "vit_base_patch16_dinov3",
        "vit_large_patch16_dinov3",
    }
    assert set(list_backbones()) == expected  # test models hidden by default
    assert {"test_resnet", "test_vit"} <= set(ALL)
    assert set(LARGE) == {"vit_base_patch16_dinov3", "vit_large_patch16_dinov3"}


@pytest.mark.parametrize("name", ALL)
def test_spec_matches_timm_pretrained_cfg(name: str) -> None:
    spec = get_backbone_spec(name)
    cfg = timm.models.get_pretrained_cfg(spec.timm_id)
    assert cfg is not None and spec.kind in ("cnn", "vit")
    assert spec.mean == tuple(cfg.mean) and spec.std == tuple(cfg.std)
    assert spec.license == cfg.license
    if "dinov3" in name:
        assert "dinov3" in spec.license and "DINOv3 License" in spec.notes


def test_registry_errors() -> None:
    with pytest.raises(ValueError, match="unknown backbone"):
        get_backbone_spec("resnet9000")
    with pytest.raises(ValueError, match="already registered"):
        register_backbone("resnet18", "resnet18", "cnn", "tv_in1k")
    with pytest.raises(ValueError, match="unknown backbone"):
        build_backbone(BackboneConfig(name="nope"))


def test_config_json_round_trip_and_validation() -> None:
    cfg = BackboneConfig(name="test_vit", in_chans=3, feature_level=-2, freeze=True)
    back = BackboneConfig(**json.loads(json.dumps(dataclasses.asdict(cfg))))
    assert back == cfg and "image_size" not in dataclasses.asdict(cfg)  # the size is the model's, given at build
    with pytest.raises(ValueError, match="in_chans"):
        BackboneConfig(in_chans=0)
    with pytest.raises(ValueError, match="image_size"):
        build_backbone(BackboneConfig(name="test_vit"), image_size=(64,))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="drop_path_rate"):
        BackboneConfig(drop_path_rate=1.5)


# ------------------------------------------------------------------------------- backbone contract


@pytest.mark.parametrize("in_chans", [1, 3])
@pytest.mark.parametrize("name", SMALL)
def test_backbone_contract(name: str, in_chans: int) -> None:
    torch.manual_seed(0)
    backbone = build_backbone(BackboneConfig(name=name, in_chans=in_chans))
    images = _images(2, in_chans).requires_grad_(True)
    out = backbone(images)
    assert out.shape == (2, backbone.out_channels, 64 // backbone.reduction, 96 // backbone.reduction)
    assert torch.isfinite(out).all()
    out.square().mean().backward()
    assert images.grad is not None and images.grad.abs().sum() > 0
    missing = [n for n, p in backbone.named_parameters() if p.grad is None]
    assert not missing, f"parameters without gradient: {missing[:5]}"

    # Normalisation buffers, from the record's statistics (mean of RGB stats for one channel).
    spec = backbone.spec
    assert backbone.mean.shape == backbone.std.shape == (1, in_chans, 1, 1)
    exp_mean = torch.tensor(spec.mean) if in_chans == 3 else torch.full((1,), sum(spec.mean) / 3)
    exp_std = torch.tensor(spec.std) if in_chans == 3 else torch.full((1,), sum(spec.std) / 3)
    torch.testing.assert_close(backbone.mean.flatten(), exp_mean)
    torch.testing.assert_close(backbone.std.flatten(), exp_std)
    assert {"mean", "std"} <= set(backbone.state_dict())
    with torch.no_grad():
        x = images.detach()
        torch.testing.assert_close(backbone(x), backbone.forward_features((x - backbone.mean) / backbone.std))

    # Wrong input -> clear ValueError.
    with pytest.raises(ValueError, match="in_chans"):
        backbone(_images(1, 2))
    with pytest.raises(ValueError, match=r"\(N, C, H, W\)"):
        backbone(_images(1, in_chans)[0])
    with pytest.raises(ValueError, match="divisible"):
        backbone(_images(1, in_chans, 64, 88))  # 88 is not a multiple of 16 or 32
    with pytest.raises(ValueError, match="float"):
        backbone((_images(1, in_chans) * 255).to(torch.uint8))


@pytest.mark.parametrize("name", ["test_resnet", "test_vit"])
def test_freeze(name: str) -> None:
    backbone = build_backbone(BackboneConfig(name=name, freeze=True))
    assert all(not p.requires_grad for p in backbone.parameters())
    parent = nn.Sequential(backbone)
    parent.train()
    assert not backbone.training and not any(m.training for m in backbone.modules())
    state = {k: v.clone() for k, v in backbone.state_dict().items()}
    backbone(_images(2, 1))
    for k, v in backbone.state_dict().items():  # BatchNorm running statistics unchanged
        torch.testing.assert_close(v, state[k], rtol=0, atol=0)
    unfrozen = build_backbone(BackboneConfig(name=name))
    unfrozen.train()
    assert unfrozen.training and all(p.requires_grad for p in unfrozen.parameters())


def test_bn_stats_update_when_not_frozen() -> None:
    backbone = build_backbone(BackboneConfig(name="test_resnet"))
    backbone.train()
    before = {k: v.clone() for k, v in backbone.state_dict().items() if "running_mean" in k}
    backbone(_images(2, 1))
    after = backbone.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_feature_level_selects_timm_level() -> None:
    info = timm.create_model("test_resnet", features_only=True).feature_info
    for level in range(len(info.channels())):
        b = build_backbone(BackboneConfig(name="test_resnet", feature_level=level))
        assert (b.out_channels, b.reduction) == (info.channels()[level], info.reduction()[level])
        assert b(_images(1, 1)).shape[1:] == (b.out_channels, 64 // b.reduction, 96 // b.reduction)
    full = count_parameters(build_backbone(BackboneConfig(name="test_resnet")))
    assert count_parameters(build_backbone(BackboneConfig(name="test_resnet", feature_level=1))) < full
    with pytest.raises(ValueError, match="feature_level"):
        build_backbone(BackboneConfig(name="test_resnet", feature_level=len(info.channels())))


def test_vit_levels_pruning_and_prefix_tokens() -> None:
    ref = timm.create_model("test_vit", num_classes=0, in_chans=1, dynamic_img_size=True).eval()
    depth = len(ref.blocks)
    with pytest.raises(ValueError, match="feature_level"):
        build_backbone(BackboneConfig(name="test_vit", feature_level=depth))
    b = build_backbone(BackboneConfig(name="test_vit", feature_level=1)).eval()
    assert b.block_index == 1 and len(b.model.blocks) == 2 and b.num_prefix_tokens == ref.num_prefix_tokens
    # Last level == timm's own forward_features patch tokens (prefix dropped, final norm applied).
    last = build_backbone(BackboneConfig(name="test_vit")).eval()
    missing, _ = last.model.load_state_dict(ref.state_dict(), strict=False)  # ref also has the head
    assert not missing
    x = _images(1, 1)
    with torch.no_grad():
        tokens = ref.forward_features((x - last.mean) / last.std)[:, ref.num_prefix_tokens :]
        expected = tokens.transpose(1, 2).reshape(1, last.out_channels, 4, 6)
        torch.testing.assert_close(last(x), expected)


def test_vit_image_size_and_dynamic_size() -> None:
    b = build_backbone(BackboneConfig(name="test_vit", drop_path_rate=0.1), image_size=(64, 80))
    assert b.model.pos_embed.shape[1] == b.num_prefix_tokens + (64 // 16) * (80 // 16)
    assert any(type(m).__name__ == "DropPath" for m in b.modules())
    assert b(_images(1, 1, 32, 48)).shape == (1, b.out_channels, 2, 3)  # other sizes interpolate


def test_state_dict_with_other_in_chans_fails_loudly() -> None:
    one = build_backbone(BackboneConfig(name="test_resnet", in_chans=1))
    three = build_backbone(BackboneConfig(name="test_resnet", in_chans=3))
    with pytest.raises(RuntimeError):
        one.load_state_dict(three.state_dict())
    one.load_state_dict(build_backbone(BackboneConfig(name="test_resnet")).state_dict())


def test_paper_backbones_at_256x320() -> None:
    expected = {
        "resnet18": (512, 32),
        "mobilenetv4_conv_small": (960, 32),
        "vit_small_patch16_dinov3": (384, 16),
    }
    x = _images(1, 1, 256, 320)
    for name, (channels, reduction) in expected.items():
        b = build_backbone(BackboneConfig(name=name), (256, 320)).eval()
        assert (b.out_channels, b.reduction) == (channels, reduction)
        with torch.no_grad():
            assert b(x).shape == (1, channels, 256 // reduction, 320 // reduction)


@pytest.mark.large
@pytest.mark.parametrize("name", LARGE)
def test_large_backbones(name: str) -> None:
    b = build_backbone(BackboneConfig(name=name), (256, 320)).eval()
    with torch.no_grad():
        out = b(_images(1, 1))
    assert out.shape == (1, b.out_channels, 4, 6) and b.reduction == 16


# ------------------------------------------------------------------------------------- projection


def test_feature_projection() -> None:
    proj = FeatureProjection(96, 48)
    assert proj.norm.num_groups == 24 and 48 % proj.norm.num_groups == 0
    feats = torch.randn(2, 96, 2, 3, requires_grad=True)
    out = proj(feats)
    assert out.shape == (2, 48, 2, 3)
    out.sum().backward()
    assert feats.grad is not None and proj.proj.weight.grad is not None
    with pytest.raises(ValueError, match="FeatureProjection expects"):
        proj(torch.randn(2, 95, 2, 3))
    assert FeatureProjection(512, 256).norm.num_groups == 32


def test_conv_neck_mixes_neighbouring_tokens() -> None:
    """The conv neck's output at a token depends on its neighbours (3x3), the linear one's only on the token."""
    feats = torch.randn(1, 8, 4, 5)
    bumped = feats.clone()
    bumped[0, :, 1, 1] += 1.0
    for kind, changed_neighbour in (("linear", False), ("conv", True)):
        torch.manual_seed(0)
        proj = FeatureProjection(8, 16, kind=kind).eval()
        # GroupNorm mixes every token through its statistics: compare before the norm of the first layer.
        a, b = proj.proj(feats), proj.proj(bumped)
        assert bool((a[0, :, 1, 2] - b[0, :, 1, 2]).abs().max() > 1e-6) is changed_neighbour
        assert proj(feats).shape == (1, 16, 4, 5)
    with pytest.raises(ValueError, match="kind must be one of"):
        FeatureProjection(8, 16, kind="mlp")


# ------------------------------------------------------------------------------------- efficiency


def test_flops_linear_counts_multiply_add_as_two() -> None:
    assert flops_per_call(nn.Linear(128, 128), torch.rand(1, 128)) == 2 * 128 * 128


def test_flops_conv() -> None:
    conv = nn.Conv2d(3, 8, kernel_size=3, padding=1)
    assert flops_per_call(conv, torch.rand(1, 3, 10, 10)) == 2 * 8 * 3 * 3 * 3 * 10 * 10


def test_count_parameters_and_parts() -> None:
    lin = nn.Linear(128, 64)
    assert count_parameters(lin) == 128 * 64 + 64
    shared = nn.Linear(4, 4)
    a, b = nn.Sequential(shared, nn.Linear(4, 2)), nn.Sequential(shared)
    b_only = nn.Linear(2, 3)
    counts = parameters_by_part({"a": a, "b": nn.Sequential(b, b_only)})
    assert counts == {"a": 20 + 10, "b": 20 + 9, "total": 20 + 10 + 9}
    b_only.weight.requires_grad_(False)
    assert count_parameters(b_only, trainable_only=True) == 3
    with pytest.raises(ValueError, match="total"):
        parameters_by_part({"total": lin})


def test_format_table_and_count() -> None:
    text = format_table([{"part": "backbone", "params": 11170240}, {"part": "decoder", "params": 5}])
    lines = text.splitlines()
    assert lines[0].split() == ["part", "params"] and set(lines[1]) <= {"-", " "}
    assert lines[2] == "backbone  11170240" and lines[3] == "decoder          5"
    assert format_count(12_500_000) == "12.50M" and format_count(10.52e9) == "10.52G" and format_count(7) == "7"
