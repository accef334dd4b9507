"""Encoder heatmap pre-training: target renderer, training, strict encoder loading, the synthetic recipe via the CLI."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import lightning as L
import pytest
import torch
from safetensors.torch import save_file
from torch.utils.data import DataLoader

from epfv2_zoo.data.batch import collate_batches
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.models.encoder_io import EncoderLoadError, apply_encoder_init, load_pretrained_encoder
from epfv2_zoo.models.registry import create_model
from epfv2_zoo.train.config import OptimConfig
from epfv2_zoo.train.heatmap import HeatmapHead, HeatmapPretrain, heatmap_argmax, heatmap_pixel_map, render_heatmaps

from epfv2_zoo.recipes import RECIPES_DIR as RECIPES
SYN = SyntheticConfig(image_size=(64, 80), clip_len=2, stride=2, sequence_length=8, train_sequences=1,
                      val_sequences=0, test_sequences=0)


@pytest.fixture(scope="module")
def batch():
    ds = SyntheticEgoDataset(SYN, "train")
    return collate_batches([ds[0], ds[2]])  # images (2, 2, 4, 1, 64, 80): 16 small images


def _module(**kw) -> HeatmapPretrain:
    torch.manual_seed(0)
    return HeatmapPretrain("epfv2-tiny", head_channels=32, optim=OptimConfig(lr=2e-3, warmup_steps=0), **kw)


# ------------------------------------------------------------------------------------------------ targets
def test_render_peak_at_joint_and_zero_when_invisible():
    pts = torch.tensor([[[3.0, 5.0], [10.25, 2.5], [7.0, 7.0]]], dtype=torch.float64)
    vis = torch.tensor([[True, True, False]])
    maps = render_heatmaps(pts, vis, (12, 16), sigma=1.5)
    assert maps.shape == (1, 3, 12, 16)
    assert maps[0, 0, 5, 3] == 1.0 and maps[0, 0].argmax() == 5 * 16 + 3
    assert torch.equal(heatmap_argmax(maps)[0, :2], torch.tensor([[3.0, 5.0], [10.0, 2.0]], dtype=torch.float64))
    assert float(maps[0, 2].abs().max()) == 0.0
    # Off-grid joint: the value at a pixel is the Gaussian of its distance (oracle written out by hand).
    y, x = 3, 11
    expect = torch.exp(torch.tensor(-((x - 10.25) ** 2 + (y - 2.5) ** 2) / (2 * 1.5**2), dtype=torch.float64))
    torch.testing.assert_close(maps[0, 1, y, x], expect)
    with pytest.raises(ValueError, match="sigma"):
        render_heatmaps(pts, vis, (12, 16), sigma=0.0)


def test_pixel_map_round_trip_between_image_and_heatmap():
    pm = heatmap_pixel_map((64, 80), (16, 20))
    uv = torch.tensor([[-0.5, -0.5], [1.5, 1.5], [79.5, 63.5]])  # image corners and the centre of the first 4x4 cell
    torch.testing.assert_close(pm.apply(uv), torch.tensor([[-0.5, -0.5], [0.0, 0.0], [19.5, 15.5]]))
    torch.testing.assert_close(pm.inverse_apply(pm.apply(uv)), uv)


def test_targets_mask_invisible_joints(batch):
    m = _module()
    target, weight = m.targets(batch)
    assert target.shape == (2, 2, 4, 26, 16, 20) and weight.shape == (2, 2, 4, 26)
    vis = batch.visibility
    assert torch.equal(weight.bool(), vis)
    assert float(target[~vis].abs().max()) == 0.0
    # The target's argmax maps back to the labelled pixel within half a heatmap cell (2 px) per axis.
    found = m.pixel_map.inverse_apply(heatmap_argmax(target))
    assert float((found - batch.joints_2d)[vis].abs().max()) <= 2.0 + 1e-4


# ------------------------------------------------------------------------------------------------ training
@pytest.mark.parametrize("kind", ["deconv", "linear"])
def test_training_steps_reduce_loss(batch, kind):
    m = _module(head=kind)
    opt = m.configure_optimizers()["optimizer"]
    target, weight = m.targets(batch)
    losses = []
    for _ in range(6):
        loss = m.heatmap_loss(m(batch.images), target, weight)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.8 * losses[0], losses


def test_linear_head_reads_each_heatmap_cell_from_its_own_token():
    torch.manual_seed(0)
    head = HeatmapHead(8, 3, reduction=16, heatmap_stride=4.0, kind="linear")
    assert head.num_upsample == 2 and head.num_joints == 3
    torch.nn.init.normal_(head.out.weight)  # away from the near-zero init, so a dependence shows
    feats = torch.randn(1, 8, 2, 3, requires_grad=True)
    maps = head(feats, (8, 12))
    assert maps.shape == (1, 3, 8, 12)
    (grad,) = torch.autograd.grad(maps[0, :, 5, 7].sum(), feats)  # cell (5, 7) lies in token (5 // 4, 7 // 4)
    touched = grad.abs().sum(1)[0] > 0
    assert touched.nonzero().tolist() == [[1, 1]]
    # Linear in the features: doubling them doubles the maps' departure from the bias-only maps.
    zero = head(torch.zeros_like(feats), (8, 12))
    torch.testing.assert_close(head(2 * feats, (8, 12)) - zero, 2 * (maps - zero))
    with pytest.raises(ValueError, match="kind"):
        HeatmapHead(8, 3, reduction=16, heatmap_stride=4.0, kind="mlp")


def test_image_size_is_checked(batch):
    with pytest.raises(ValueError, match="image_size"):
        _module()(batch.images[..., :32, :])


# ------------------------------------------------------------------------------------------------ strict loading
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, batch):
    """A real HeatmapPretrain Lightning checkpoint after two training steps."""

    class Loader(L.LightningDataModule):
        def train_dataloader(self):
            return DataLoader([batch, batch], batch_size=None)  # already collated

    m = _module()
    trainer = L.Trainer(max_steps=2, accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(m, Loader())
    path = tmp_path_factory.mktemp("hm") / "heatmap.ckpt"
    trainer.save_checkpoint(path)
    return path, {k: v.clone() for k, v in m.backbone.state_dict().items()}


def test_round_trip_into_epfv2_tiny(checkpoint):
    path, trained = checkpoint
    # Hyper-parameters pickle the OptimConfig dataclass: the weights-only loader allows zoo dataclasses only.
    assert "epfv2_zoo.train.config.OptimConfig" in torch.serialization.get_unsafe_globals_in_checkpoint(str(path))
    raw = torch.load(path, map_location="cpu", weights_only=False)
    assert raw["epfv2_encoder"]["prefix"] == "backbone."
    assert raw["epfv2_encoder"]["backbone_config"]["name"] == "test_resnet"
    model = create_model("epfv2-tiny")
    assert any(not torch.equal(model.backbone.state_dict()[k], v) for k, v in trained.items())
    report = apply_encoder_init(model, path)
    assert report.prefix == "backbone." and report.num_tensors == len(trained) and report.num_ignored > 0
    for k, v in model.backbone.state_dict().items():
        assert torch.equal(v, trained[k]), k


def test_the_training_system_loads_the_encoder_and_refuses_it_with_init_from(checkpoint, tmp_path):
    from epfv2_zoo.train.supervised import EPFv2Supervised

    path, trained = checkpoint
    system = EPFv2Supervised("epfv2-tiny", encoder_from=str(path), freeze_backbone=True)
    for k, v in system.model.backbone.state_dict().items():
        assert torch.equal(v, trained[k]), k
    assert not any(p.requires_grad for p in system.model.backbone.parameters())
    with pytest.raises(ValueError, match="init_from .* and encoder_from .* both set the backbone"):
        EPFv2Supervised("epfv2-tiny", init_from=str(tmp_path / "published"), encoder_from=str(path))


def test_safetensors_with_model_prefix(tmp_path, checkpoint):
    _, trained = checkpoint
    path = tmp_path / "supervised_like.safetensors"
    state = {f"model.backbone.{k}": v for k, v in trained.items()}
    state["model.query.mlp.weight"] = torch.zeros(2, 2)  # other parts of a training system are ignored
    save_file(state, str(path))
    model = create_model("epfv2-tiny")
    report = load_pretrained_encoder(model, path)  # auto finds model.backbone.
    assert report.prefix == "model.backbone." and report.num_ignored == 1
    assert all(torch.equal(v, trained[k]) for k, v in model.backbone.state_dict().items())
    # The EPFv1 pitfall: the un-stripped prefix loads nothing, and says so instead of passing silently.
    with pytest.raises(EncoderLoadError, match=rf"{len(trained)} missing keys: .*model\.bn1\.weight"):
        load_pretrained_encoder(create_model("epfv2-tiny"), path, prefix="backbone.")


def test_missing_and_mismatched_keys_raise(tmp_path, checkpoint):
    _, trained = checkpoint
    state = {f"backbone.{k}": v for k, v in trained.items()}
    first = next(k for k in trained if k.endswith("weight") and trained[k].ndim == 4)
    del state[f"backbone.{first}"]
    save_file(state, str(tmp_path / "missing.safetensors"))
    with pytest.raises(EncoderLoadError, match=rf"prefixes tried: \['backbone\.'.*: 1 missing keys: {re.escape(first)}$"):
        load_pretrained_encoder(create_model("epfv2-tiny"), tmp_path / "missing.safetensors")
    state[f"backbone.{first}"] = torch.zeros(1, 1, 1, 1)
    save_file(state, str(tmp_path / "shape.safetensors"))
    with pytest.raises(EncoderLoadError, match=rf"1 shape mismatches: {re.escape(first)}: weights \(1, 1, 1, 1\) vs model"):
        load_pretrained_encoder(create_model("epfv2-tiny"), tmp_path / "shape.safetensors")
    save_file({f"junk.{k}": v for k, v in trained.items()}, str(tmp_path / "unknown.safetensors"))
    with pytest.raises(EncoderLoadError, match="found none; tried"):
        load_pretrained_encoder(create_model("epfv2-tiny"), tmp_path / "unknown.safetensors")


def test_foreign_pickled_globals_are_refused(tmp_path, checkpoint):
    import fractions

    _, trained = checkpoint
    path = tmp_path / "foreign.ckpt"
    torch.save({"state_dict": {f"backbone.{k}": v for k, v in trained.items()}, "extra": fractions.Fraction(1, 3)}, path)
    with pytest.raises(EncoderLoadError, match=r"refusing to unpickle globals \['fractions.Fraction'\]"):
        load_pretrained_encoder(create_model("epfv2-tiny"), path)


def test_backbone_config_mismatch_raises(checkpoint):
    path, _ = checkpoint
    model = create_model("epfv2-tiny")
    model.backbone.config = dataclasses.replace(model.backbone.config, in_chans=3)
    with pytest.raises(EncoderLoadError, match="in_chans: weights 1 vs model 3"):
        load_pretrained_encoder(model, path)


# ------------------------------------------------------------------------------------------------ recipe via the CLI
def test_synthetic_recipe_fast_dev_run(tmp_path):
    from epfv2_zoo.cli import main

    recipe = RECIPES / "synthetic_heatmap.yaml"
    rc = main(["fit", "--config", str(recipe), "--trainer.fast_dev_run", "true",
               "--trainer.default_root_dir", str(tmp_path / "run"),
               "--model.init_args.overrides", '{"image_size": [64, 80]}',
               "--model.init_args.heatmap_size", "[16, 20]", "--model.init_args.head_channels", "16",
               "--data.init_args.config.image_size", "[64, 80]", "--data.init_args.config.sequence_length", "2",
               "--data.init_args.config.train_sequences", "1", "--data.init_args.config.val_sequences", "1",
               "--data.init_args.config.test_sequences", "0", "--data.init_args.batch_size", "2"])
    assert rc == 0
    ckpt = tmp_path / "run" / "checkpoints" / "last.ckpt"
    # fast_dev_run still writes last.ckpt (save_last) under default_root_dir; it loads strictly into epfv2-tiny.
    assert load_pretrained_encoder(create_model("epfv2-tiny"), ckpt).prefix == "backbone."


def test_r18_recipe_parses_and_matches_epfv1_settings(capsys):
    import yaml

    from epfv2_zoo.cli import main

    with pytest.raises(SystemExit):  # --print_config prints the parsed config and exits without building anything
        main(["fit", "--config", str(RECIPES / "heatmap_pretrain_r18.yaml"), "--print_config"])
    cfg = yaml.safe_load(capsys.readouterr().out)
    model, data = cfg["model"]["init_args"], cfg["data"]["init_args"]
    assert model["optim"]["weight_decay"] == 0.005 and model["loss_weight"] == 10.0
    assert data["batch_size"] * data["train"]["clip_len"] * 4 == 64  # 64 images per step, as EPFv1
    m = HeatmapPretrain(model["arch"], heatmap_size=tuple(model["heatmap_size"]))  # random init: no download
    # the data states no size of its own: `epfv2 fit` gives it the model's, the architecture's 256x320
    assert m.head.num_upsample == 3 and m.image_size == (256, 320) and data["train"]["image_size"] is None
    with torch.no_grad():
        assert m(torch.rand(1, 1, 1, 1, 256, 320)).shape == (1, 1, 1, 26, 64, 80)
