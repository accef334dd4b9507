"""Recipe overlays (recipes/overlays): the GPU speed switches run on a CPU in tiny form, the multi-node and
shard overlays compose onto the paper recipes, and the switches change nothing but rounding."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml
from torch import nn

from epfv2_zoo.cli import main
from epfv2_zoo.recipes import list_overlays, recipe_path
from epfv2_zoo.train.config import OptimConfig, PerformanceConfig
from epfv2_zoo.train.supervised import adamw_with_schedule, apply_performance

SMOKE_DATA = str(Path(__file__).resolve().parent / "fixtures" / "smoke_data.yaml")


def printed_config(capsys, *configs: str) -> dict:
    args = ["fit"]
    for c in configs:
        args += ["--config", c]
    capsys.readouterr()
    with pytest.raises(SystemExit) as done:
        main([*args, "--print_config"])
    assert done.value.code in (0, None)
    return yaml.safe_load(capsys.readouterr().out)


def test_the_overlays_are_packaged_and_named():
    assert set(list_overlays()) == {"overlays/gpu_fast", "overlays/multinode", "overlays/shards_egobody3m",
                                    "overlays/shards_ego4view", "overlays/shards_als"}
    assert recipe_path("overlays/gpu_fast").is_file()
    with pytest.raises(FileNotFoundError, match="overlays/gpu_fast"):
        recipe_path("overlays/gpu_fats")


@pytest.mark.parametrize("recipe, overlay, module", [
    ("egobody3m_r18", "overlays/shards_egobody3m", "ShardDataModule"),
    ("ego4view_r18_sf", "overlays/shards_ego4view", "ShardDataModule"),
    ("egobody3m_als_r18", "overlays/shards_als", "ShardALSDataModule"),
])
def test_shard_overlays_swap_only_the_data(capsys, recipe, overlay, module):
    plain = printed_config(capsys, recipe)
    sharded = printed_config(capsys, recipe, overlay)
    assert sharded["data"]["class_path"] == f"epfv2_zoo.train.data.{module}"
    assert sharded["data"]["init_args"]["train"].startswith("data/shards/")
    assert sharded["model"] == plain["model"] and sharded["trainer"] == plain["trainer"]


def test_multinode_and_gpu_overlays_compose_onto_a_paper_recipe(capsys):
    cfg = printed_config(capsys, "egobody3m_r18", "overlays/gpu_fast", "overlays/multinode")
    trainer, init = cfg["trainer"], cfg["model"]["init_args"]
    assert (trainer["strategy"], trainer["num_nodes"], trainer["devices"]) == ("ddp", 2, 8)
    assert trainer["precision"] == "bf16-mixed" and trainer["sync_batchnorm"] is True
    assert init["optim"]["fused"] is True and init["optim"]["lr"] == 0.001  # merged field by field
    assert init["performance"] == {"channels_last": True, "compile_backbone": True, "compile_mode": None,
                                   "compile_backend": "inductor"}


def test_gpu_fast_trains_the_tiny_model_on_a_cpu(tmp_path):
    """bf16 autocast, fused AdamW with clipping, channels-last and a compiled backbone (eager backend: traced by
    dynamo without code generation) through the real CLI; the checkpoint keeps the plain parameter names."""
    assert main(["fit", "--config", "synthetic_tiny", "--config", "overlays/gpu_fast", "--data", SMOKE_DATA,
                 "--model.init_args.performance.compile_backend", "eager", "--trainer.max_steps", "2",
                 "--trainer.val_check_interval", "2", "--trainer.limit_val_batches", "1", "--trainer.logger", "false",
                 "--trainer.enable_progress_bar", "false", "--trainer.default_root_dir", str(tmp_path)]) == 0
    ckpt = torch.load(next(tmp_path.rglob("last.ckpt")), weights_only=False, map_location="cpu")
    assert ckpt["global_step"] == 2
    assert not any("_orig_mod" in k for k in ckpt["state_dict"])
    assert all(torch.isfinite(v).all() for v in ckpt["state_dict"].values() if v.is_floating_point())
    assert ckpt["epfv2"]["metrics"]["val/mpjpe"] > 0


def test_channels_last_and_compile_keep_names_and_outputs():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(1, 8, 3, padding=1), nn.BatchNorm2d(8), nn.ReLU(), nn.Conv2d(8, 4, 3)).eval()
    x = torch.rand(2, 1, 16, 20)
    expected, names = net(x), list(net.state_dict())
    apply_performance(net, PerformanceConfig(channels_last=True, compile_backbone=True, compile_backend="eager"))
    assert net[0].weight.is_contiguous(memory_format=torch.channels_last)
    assert list(net.state_dict()) == names
    torch.testing.assert_close(net(x), expected, atol=1e-5, rtol=1e-5)


def test_fused_adamw_takes_the_same_step():
    steps = {}
    for fused in (False, True):
        torch.manual_seed(0)
        net = nn.Linear(6, 3)
        opt = adamw_with_schedule(net, OptimConfig(lr=1e-2, warmup_steps=0, fused=fused), total_steps=10)["optimizer"]
        assert opt.defaults["fused"] is (True if fused else None)
        for _ in range(3):
            opt.zero_grad()
            net(torch.ones(4, 6)).square().sum().backward()
            opt.step()
        steps[fused] = net.weight.detach().clone()
    torch.testing.assert_close(steps[True], steps[False], atol=1e-6, rtol=1e-5)
