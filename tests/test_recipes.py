"""Every recipe parses through the real CLI, and each training recipe runs `fast_dev_run` with its own model and
objective, on tiny synthetic data (the real datasets are absent here) and small images."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml

from epfv2_zoo.recipes import RECIPES_DIR
from epfv2_zoo.cli import main

REPO = Path(__file__).resolve().parents[1]
RECIPES = sorted(RECIPES_DIR.glob("*.yaml"))
FIXTURES = REPO / "tests" / "fixtures"
SIZE = {"image_size": [64, 96]}

#: recipe -> (data fixture, extra model overrides, extra CLI args). Recipes with their own tests are not repeated.
FAST_DEV_RUN = {
    "synthetic_tiny": ("smoke_data", {}, []),
    "synthetic_r18": ("smoke_data", SIZE, []),
    "synthetic_small": ("smoke_data", {}, ["ENCODER"]),
    "synthetic_teacher_r50": ("smoke_data", SIZE, []),
    "synthetic_sf": ("smoke_data", SIZE, []),
    "egobody3m_r18": ("smoke_data", SIZE, ["--trainer.precision", "32-true"]),
    "egobody3m_r50": ("smoke_data", SIZE, ["--trainer.precision", "32-true"]),
    "egobody3m_mnv4s": ("smoke_data", SIZE, ["--trainer.precision", "32-true"]),
    "ego4view_r18_sf": ("smoke_data", {**SIZE, "skeleton": "egobody3m", "backbone__in_chans": 1},
                        ["--trainer.precision", "32-true"]),
    "synthetic_als_r18": ("smoke_als_data", SIZE, ["TEACHER"]),
    "egobody3m_als_r18": ("smoke_als_data", SIZE, ["TEACHER", "--trainer.precision", "32-true"]),
    "egobody3m_als_mnv4s": ("smoke_als_data", SIZE, ["TEACHER", "--trainer.precision", "32-true"]),
    "synthetic_finetune_headset_b": ("smoke_data", {**SIZE, "num_views": 3},
                                     ["INIT", "--data.init_args.train_split", "headset_b_train",
                                      "--data.init_args.val_split", "headset_b_test"]),
    "synthetic_finetune_headset_b_small": ("smoke_data", {"num_views": 3},  # from the bundled epfv2-small-synth
                                           ["--data.init_args.train_split", "headset_b_train",
                                            "--data.init_args.val_split", "headset_b_test"]),
    "finetune_new_headset": ("smoke_data", {"num_views": 3},  # from the bundled epfv2-r18 (its 128x160, kpt head)
                             ["--data.init_args.train_split", "headset_b_train",
                              "--data.init_args.val_split", "headset_b_test", "--trainer.precision", "32-true"]),
    "egobody3m_epfv1_r18": ("smoke_data", SIZE, ["--trainer.precision", "32-true"]),
    "egobody3m_lstm_r18": ("smoke_data", SIZE, ["--trainer.precision", "32-true"]),
    "synthetic_epfv1_small": ("smoke_data", {}, ["ENCODER"]),
    "synthetic_lstm_small": ("smoke_data", {}, ["ENCODER"]),
}
#: the DINOv3 teachers (ViT-B/L): the same code path as epfv2-dinov3-s in tests/test_model.py; run with `-m large`.
LARGE = {name: ("smoke_data", {**SIZE, "backbone__pretrained": False}, ["--trainer.precision", "32-true"])
         for name in ("egobody3m_dinov3_b_teacher", "egobody3m_dinov3_l_teacher")}
OWN_TESTS = {"synthetic_heatmap", "heatmap_pretrain_r18", "synthetic_pseudo_label", "synthetic_als_offline_r18",
             "synthetic_heatmap_wide", "synthetic_small_wide", "synthetic_heatmap_mnv4s", "synthetic_mnv4s",
             "synthetic_mnv4s_wide", "synthetic_epfv1_mnv4s_wide", "synthetic_lstm_mnv4s_wide",
             "synthetic_heatmap_r18", "synthetic_r18_wide"}


def test_every_recipe_is_covered():
    names = {p.stem for p in RECIPES}
    assert names == set(FAST_DEV_RUN) | set(LARGE) | OWN_TESTS


def test_every_recipe_key_is_commented():
    for path in RECIPES:
        lines = path.read_text().splitlines()
        assert lines[0].startswith("#"), f"{path.name} starts without a header comment"


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.stem)
def test_recipe_parses(path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fit", "--config", str(path), "--print_config"])
    assert exc.value.code == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    assert printed["model"]["class_path"].startswith(("epfv2_zoo.train.", "epfv2_zoo."))


@pytest.fixture(scope="module")
def published(tmp_path_factory):
    """Random-weight 4-view models at 64x96 published as repo folders (a tiny teacher, an r18 to fine-tune)."""
    from epfv2_zoo.data.synthetic import default_rig
    from epfv2_zoo.hub import publish_model
    from epfv2_zoo.models.registry import create_model

    root = tmp_path_factory.mktemp("published")
    rig = default_rig((64, 96))
    out = {}
    for key, arch in (("teacher", "epfv2-tiny"), ("r18", "epfv2-r18")):
        model = create_model(arch, num_views=4, **SIZE)
        out[key] = str(publish_model(model, rig, root / key, f"test-{key}", training_data="random weights (test)").path)
    return out


#: A tiny run of a recipe on its own data config (its motion repertoire kept): one step, 2-frame sequences.
TINY_RUN = ["--trainer.fast_dev_run", "true", "--trainer.logger", "false", "--trainer.enable_progress_bar", "false",
            "--data.init_args.config.sequence_length", "2", "--data.init_args.config.clip_len", "2",
            "--data.init_args.config.train_sequences", "1", "--data.init_args.config.val_sequences", "1",
            "--data.init_args.config.test_sequences", "0", "--data.init_args.batch_size", "2"]


def _heatmap_stage(recipe: str, root: Path) -> str:
    assert main(["fit", "--config", str(RECIPES_DIR / f"{recipe}.yaml"), "--trainer.default_root_dir", str(root),
                 "--model.init_args.head_channels", "16", *TINY_RUN]) == 0
    return str(root / "checkpoints" / "last.ckpt")


@pytest.fixture(scope="module")
def heatmap_encoder(tmp_path_factory):
    """A heatmap pre-training checkpoint of epfv2-tiny at 64x96 from recipes/synthetic_heatmap.yaml (one step): the
    first stage of the two-stage synthetic_small recipe."""
    return _heatmap_stage("synthetic_heatmap", tmp_path_factory.mktemp("heatmap"))


def test_wide_motion_recipes_run_both_stages_on_their_own_motion(tmp_path):
    """synthetic_heatmap_wide then synthetic_small_wide, each one step on the wide motion it states."""
    encoder = _heatmap_stage("synthetic_heatmap_wide", tmp_path / "heatmap")
    assert main(["fit", "--config", str(RECIPES_DIR / "synthetic_small_wide.yaml"), "--model.init_args.encoder_from",
                 encoder, "--trainer.default_root_dir", str(tmp_path / "small"), *TINY_RUN]) == 0
    from epfv2_zoo.hub.publish import read_checkpoint

    ckpt = read_checkpoint(tmp_path / "small" / "checkpoints" / "last.ckpt")
    data = yaml.safe_load(ckpt.run_config)["data"]["init_args"]["config"]
    assert ckpt.recipe == "synthetic_small_wide"
    assert data["motion_kinds"] == "wide" and data["held_out_kinds"] == ["crawl", "jump"]


def test_mnv4s_recipes_run_both_stages_with_limb_layers(tmp_path):
    """synthetic_heatmap_mnv4s then synthetic_mnv4s (EPFv2 MobileNetV4-S's two stages), each one step on their own
    data: 128x160 views of the limb-layer motion, the second stage from the first's frozen encoder."""
    encoder = _heatmap_stage("synthetic_heatmap_mnv4s", tmp_path / "heatmap")
    assert main(["fit", "--config", str(RECIPES_DIR / "synthetic_mnv4s.yaml"), "--model.init_args.encoder_from",
                 encoder, "--trainer.default_root_dir", str(tmp_path / "mnv4s"), *TINY_RUN]) == 0
    from epfv2_zoo.hub.publish import read_checkpoint

    ckpt = read_checkpoint(tmp_path / "mnv4s" / "checkpoints" / "last.ckpt")
    data = yaml.safe_load(ckpt.run_config)["data"]["init_args"]["config"]
    assert ckpt.recipe == "synthetic_mnv4s" and ckpt.model_config.image_size == (128, 160)
    # the data states no size of its own: epfv2 fit gave it the model's (a wrong size would have failed the step)
    assert data["limb_layers"] is True and data["image_size"] is None
    # the wide variant: the same stage 2 from the same encoder on the wide motion, crawling and jumping held out
    assert main(["fit", "--config", str(RECIPES_DIR / "synthetic_mnv4s_wide.yaml"), "--model.init_args.encoder_from",
                 encoder, "--trainer.default_root_dir", str(tmp_path / "mnv4s_wide"), *TINY_RUN]) == 0
    wide = read_checkpoint(tmp_path / "mnv4s_wide" / "checkpoints" / "last.ckpt")
    data = yaml.safe_load(wide.run_config)["data"]["init_args"]["config"]
    assert wide.recipe == "synthetic_mnv4s_wide" and wide.model_config.heads.refine == "kpt"
    assert data["motion_kinds"] == "wide" and data["held_out_kinds"] == ["crawl", "jump"]
    # its Table 1 baselines: the same stage 2 with another architecture, on the same encoder, input and data
    baselines = (("synthetic_epfv1_mnv4s_wide", "epfv1"), ("synthetic_lstm_mnv4s_wide", "egobody3m_lstm"))
    for recipe, architecture in baselines:
        root = tmp_path / recipe
        assert main(["fit", "--config", str(RECIPES_DIR / f"{recipe}.yaml"), "--model.init_args.encoder_from", encoder,
                     "--trainer.default_root_dir", str(root), *TINY_RUN]) == 0
        baseline = read_checkpoint(root / "checkpoints" / "last.ckpt")
        assert baseline.recipe == recipe and baseline.model_config.architecture == architecture
        assert baseline.model_config.image_size == (128, 160)
        assert yaml.safe_load(baseline.run_config)["data"]["init_args"]["config"] == data


@pytest.mark.parametrize("recipe, architecture", [("synthetic_epfv1_small", "epfv1"),
                                                  ("synthetic_lstm_small", "egobody3m_lstm")])
def test_baseline_recipes_train_through_the_cli(recipe, architecture, heatmap_encoder, tmp_path):
    """A Table 1 baseline recipe, one step on its own data config from the heatmap-pre-trained encoder: the checkpoint
    holds the baseline's config and loads back into the same network."""
    assert main(["fit", "--config", str(RECIPES_DIR / f"{recipe}.yaml"), "--model.init_args.encoder_from",
                 heatmap_encoder, "--trainer.default_root_dir", str(tmp_path), *TINY_RUN]) == 0
    from epfv2_zoo.hub.publish import read_checkpoint
    from epfv2_zoo.models.build import build_model

    ckpt = read_checkpoint(tmp_path / "checkpoints" / "last.ckpt")
    assert ckpt.recipe == recipe and ckpt.model_config.architecture == architecture
    model = build_model(ckpt.model_config)
    model.load_state_dict(ckpt.state_dict, strict=True)
    assert type(model).__module__.startswith("epfv2_zoo.models.baselines")


def _run(name: str, spec, published, tmp_path, request=None):
    fixture, extra_overrides, extra = spec
    path = RECIPES_DIR / f"{name}.yaml"
    recipe = yaml.safe_load(path.read_text())
    overrides = {**(recipe["model"]["init_args"].get("overrides") or {}), **extra_overrides}
    args = ["fit", "--config", str(path), "--data", str(FIXTURES / f"{fixture}.yaml"),
            "--model.init_args.overrides", json.dumps(overrides), "--trainer.fast_dev_run", "true",
            "--trainer.default_root_dir", str(tmp_path), "--trainer.logger", "false",
            "--trainer.enable_progress_bar", "false", "--trainer.accelerator", "cpu"]
    for item in extra:
        if item == "TEACHER":
            args += ["--model.init_args.teacher", published["teacher"]]
        elif item == "INIT":
            args += ["--model.init_args.init_from", published["r18"]]
        elif item == "ENCODER":
            args += ["--model.init_args.encoder_from", request.getfixturevalue("heatmap_encoder")]
        else:
            args.append(item)
    assert main(args) == 0


@pytest.mark.parametrize("name", sorted(FAST_DEV_RUN))
def test_recipe_fast_dev_run(name, published, tmp_path, request):
    _run(name, FAST_DEV_RUN[name], published, tmp_path, request)


@pytest.mark.large
@pytest.mark.parametrize("name", sorted(LARGE))
def test_large_recipe_fast_dev_run(name, published, tmp_path):
    _run(name, LARGE[name], published, tmp_path)


def test_the_r18_recipes_are_the_mnv4s_stages_on_resnet18(tmp_path):
    """synthetic_heatmap_r18 then synthetic_r18_wide, each one step: the two stages of the default's recipe with the
    ResNet-18 backbone (its stride-16 layer3), the same input and data, the second from the first's encoder."""
    from epfv2_zoo.hub.publish import read_checkpoint

    encoder = _heatmap_stage("synthetic_heatmap_r18", tmp_path / "heatmap")
    assert main(["fit", "--config", str(RECIPES_DIR / "synthetic_r18_wide.yaml"), "--model.init_args.encoder_from",
                 encoder, "--trainer.default_root_dir", str(tmp_path / "r18"), *TINY_RUN]) == 0
    r18 = read_checkpoint(tmp_path / "r18" / "checkpoints" / "last.ckpt")
    assert r18.recipe == "synthetic_r18_wide" and r18.model_config.backbone.name == "resnet18"
    assert r18.model_config.image_size == (128, 160) and r18.model_config.heads.refine == "kpt"
    # the backbone's weights stayed the encoder's through the step (frozen); its BatchNorm statistics followed the
    # data, as the mnv4s stage did (frozen_bn_stats: updated)
    from epfv2_zoo.models.build import build_epfv2
    from epfv2_zoo.models.encoder_io import apply_encoder_init

    fresh = build_epfv2(r18.model_config)
    apply_encoder_init(fresh, encoder)
    weights = {k: p for k, p in fresh.named_parameters() if k.startswith("backbone.")}
    assert weights and all(torch.equal(r18.state_dict[k], p) for k, p in weights.items())
    assert not torch.equal(r18.state_dict["backbone.model.bn1.running_mean"],
                           fresh.state_dict()["backbone.model.bn1.running_mean"])
    assert yaml.safe_load(r18.run_config)["model"]["init_args"]["frozen_bn_stats"] == "updated"
