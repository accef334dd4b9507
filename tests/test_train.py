"""The training layer through the real CLI: fit, checkpoints, overfitting, resume, and DDP on 2 CPU processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from epfv2_zoo.recipes import RECIPES_DIR
from epfv2_zoo.cli import main

REPO = Path(__file__).resolve().parents[1]
SMOKE_DATA = str(REPO / "tests" / "fixtures" / "smoke_data.yaml")
TINY = str(RECIPES_DIR / "synthetic_tiny.yaml")


def fit(tmp_path: Path, *extra: str, config: str = TINY) -> None:
    assert main(["fit", "--config", config, "--data", SMOKE_DATA, "--trainer.default_root_dir", str(tmp_path),
          "--trainer.enable_progress_bar", "false", "--trainer.logger", "false", *extra]) == 0


def last_checkpoint(root: Path) -> Path:
    ckpts = sorted(root.rglob("*.ckpt"), key=lambda p: p.stat().st_mtime)
    assert ckpts, f"no checkpoint under {root}"
    return ckpts[-1]


def test_fit_writes_a_checkpoint_with_the_zoo_metadata(tmp_path):
    fit(tmp_path, "--trainer.max_steps", "2", "--trainer.val_check_interval", "2")
    ckpt = torch.load(last_checkpoint(tmp_path), map_location="cpu", weights_only=True)
    meta = ckpt["epfv2"]
    assert meta["model_config"]["name"] == "epfv2-tiny"
    assert meta["model_config"]["num_views"] == 4
    assert meta["rig"]["name"] and len(meta["rig"]["cameras"]) == 4
    assert "val/mpjpe" in meta["metrics"] and meta["metrics"]["val/mpjpe"] > 0  # from step 2, not the sanity check
    assert all(k.startswith("model.") for k in ckpt["state_dict"])
    assert not list(tmp_path.rglob(".tmp-*")), "atomic checkpoint writes leave no temporary files"


def test_print_config_composes(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fit", "--config", TINY, "--data", SMOKE_DATA, "--model.init_args.overrides",
              '{"decoder__temporal": false}', "--print_config"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "decoder__temporal: false" in out
    assert "clip_len: 4" in out
    # the switch is merged onto the recipe's overrides: its view count and input size stay
    overrides = yaml.safe_load(out)["model"]["init_args"]["overrides"]
    assert overrides == {"num_views": 4, "image_size": [64, 96], "decoder__temporal": False}


def test_override_flags_merge_onto_the_configs_overrides():
    from epfv2_zoo.train.cli import merge_override_args

    layer = "model:\n  init_args:\n    overrides: {num_views: 4, image_size: [64, 96]}\n"
    args = ["--config", layer, "--model.init_args.overrides={num_views: 3}", "--trainer.max_steps", "2"]
    merged = merge_override_args(args)
    assert merged[2] == "--model.init_args.overrides"
    assert yaml.safe_load(merged[3]) == {"num_views": 3, "image_size": [64, 96]}
    assert merged[4:] == ["--trainer.max_steps", "2"]
    # without overrides in any config, or for a value that is not a mapping, nothing changes
    assert merge_override_args(args[2:]) == args[2:]
    assert merge_override_args(["--config", layer, "--model.overrides", "null"]) == ["--config", layer,
                                                                                      "--model.overrides", "null"]


def test_a_model_overfits_a_small_fixed_set():
    import lightning as L

    from epfv2_zoo.data.batch import collate_batches
    from epfv2_zoo.data.synthetic import SyntheticConfig
    from epfv2_zoo.metrics.functional import mpjpe
    from epfv2_zoo.train.config import OptimConfig
    from epfv2_zoo.train.data import SyntheticDataModule
    from epfv2_zoo.train.supervised import EPFv2Supervised

    L.seed_everything(0)
    cfg = SyntheticConfig(image_size=(64, 80), clip_len=4, stride=4, sequence_length=8, train_sequences=1,
                          val_sequences=1, test_sequences=1)
    dm = SyntheticDataModule(config=cfg, batch_size=2)
    module = EPFv2Supervised(arch="epfv2-tiny", overrides={"num_views": 4}, optim=OptimConfig(lr=2e-3, warmup_steps=5))
    clips = collate_batches([dm.dataset("train")[i] for i in range(len(dm.dataset("train")))])

    def error_cm() -> float:
        module.eval()
        with torch.no_grad():
            out = module.model(clips)
        module.train()
        return 100 * float(mpjpe(out.joints_headset, clips.joints_headset, clips.joint_valid))

    before = error_cm()
    trainer = L.Trainer(max_steps=150, accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, num_sanity_val_steps=0, limit_val_batches=0)
    trainer.fit(module, datamodule=dm)
    after = error_cm()
    assert after < 0.35 * before, f"MPJPE on the training clips went from {before:.2f} cm to {after:.2f} cm"


def test_resume_from_last_checkpoint_matches_an_uninterrupted_run(tmp_path):
    """``--ckpt_path last`` with the recipe's own checkpoint callback and its TensorBoard logger on, as a user runs
    it: Lightning looks for ``last.ckpt`` before the callbacks' setup, where a logger would point it at a new
    ``version_N`` folder. The resumed run trains steps 3-5 only (the batch log says so) and ends where the
    uninterrupted run does."""
    import json
    import shutil

    # trainer_cpu's last callback is the RunCheckpoint: every 3 steps, every checkpoint kept
    args = ("--trainer.val_check_interval", "3", "--trainer.limit_val_batches", "1", "--trainer.max_steps", "6",
            "--trainer.logger", "true", "--trainer.callbacks.every_n_train_steps=3",
            "--trainer.callbacks.save_top_k=-1")
    fit(tmp_path / "full", *args)
    # A run killed after step 3 leaves its step-3 checkpoint as last.ckpt; resume it with `--ckpt_path last`.
    step3 = next((tmp_path / "full" / "checkpoints").glob("*step=3.ckpt"))
    killed = tmp_path / "killed" / "checkpoints"
    killed.mkdir(parents=True)
    shutil.copy(step3, killed / "last.ckpt")
    (tmp_path / "killed" / "lightning_logs" / "version_0").mkdir(parents=True)  # the killed run's own logs
    fit(tmp_path / "killed", *args, "--ckpt_path", "last", "--trainer.callbacks+=epfv2_zoo.train.callbacks.BatchLog")
    steps = [json.loads(line)["step"] for line in (tmp_path / "killed" / "batches" / "rank0.jsonl").open()]
    assert steps == [3, 4, 5]
    full = torch.load(next((tmp_path / "full").rglob("*step=6.ckpt")), weights_only=True)
    resumed = torch.load(next((tmp_path / "killed").rglob("*step=6.ckpt")), weights_only=True)
    assert resumed["global_step"] == full["global_step"] == 6
    assert full["state_dict"].keys() == resumed["state_dict"].keys()
    for k, v in full["state_dict"].items():
        torch.testing.assert_close(resumed["state_dict"][k], v, atol=1e-6, rtol=0, msg=k)


@pytest.mark.slow
def test_ddp_with_two_cpu_processes_through_the_cli(tmp_path):
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "epfv2_zoo.cli", "fit", "--config", TINY, "--data", SMOKE_DATA,
           "--trainer.strategy", "ddp", "--trainer.devices", "2", "--trainer.accelerator", "cpu",
           "--trainer.max_steps", "2", "--trainer.val_check_interval", "2", "--trainer.enable_progress_bar", "false",
           "--trainer.logger", "false", "--trainer.default_root_dir", str(tmp_path)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = torch.load(last_checkpoint(tmp_path), weights_only=True)
    assert ckpt["global_step"] == 2
    assert ckpt["epfv2"]["metrics"]["val/mpjpe"] > 0


def test_shuffle_order_follows_the_run_seed(monkeypatch):
    """The training order is a function of (run seed, epoch): seed_everything(k) changes it, as under DDP."""
    import lightning as L

    from epfv2_zoo.train.data import EpochSeededSampler, run_seed

    monkeypatch.delenv("PL_GLOBAL_SEED", raising=False)
    assert run_seed() == 0
    L.seed_everything(3, verbose=False)
    assert run_seed() == 3
    orders = {seed: list(EpochSeededSampler(50, seed=seed)) for seed in (0, 3)}
    assert orders[0] != orders[3] and sorted(orders[3]) == list(range(50))
    again = EpochSeededSampler(50, seed=3)
    assert list(again) == orders[3]
    again.set_epoch(1)
    assert list(again) != orders[3]


def test_frozen_parts_keep_their_batchnorm_statistics_and_trainable_patterns():
    from epfv2_zoo.train.supervised import EPFv2Supervised

    # as built (Lightning fits a module in the mode it was built in) and after train()
    for frozen in (EPFv2Supervised(arch="epfv2-tiny", freeze_backbone=True),
                   EPFv2Supervised(arch="epfv2-tiny", freeze_backbone=True).train()):
        bns = [m for m in frozen.model.backbone.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
        assert bns and all(not m.training for m in bns)  # frozen: running statistics are not updated
        assert frozen.model.query.training  # the rest trains
    only = EPFv2Supervised(arch="epfv2-tiny", trainable=["^camera_embedding_", r"cross_attn\.out_proj\."])
    names = {n for n, p in only.model.named_parameters() if p.requires_grad}
    assert names and all(n.startswith("camera_embedding_") or ".cross_attn.out_proj." in n for n in names)
    assert "camera_embedding_refine" in names and any(n.endswith("cross_attn.out_proj.weight") for n in names)
    assert all(not m.training for m in only.model.backbone.modules()
               if isinstance(m, torch.nn.modules.batchnorm._BatchNorm))
    assert all(not m.training for m in only.train().model.backbone.modules()
               if isinstance(m, torch.nn.modules.batchnorm._BatchNorm))
    with pytest.raises(ValueError, match="match no parameter"):
        EPFv2Supervised(arch="epfv2-tiny", trainable=["camera_embeding"])


def test_backbone_lr_scale_groups_follow_the_schedule():
    from epfv2_zoo.train.config import OptimConfig
    from epfv2_zoo.train.supervised import adamw_with_schedule

    from epfv2_zoo import create_model

    net = create_model("epfv2-tiny")
    cfg = OptimConfig(lr=1e-3, warmup_steps=0, decay="none", backbone_lr_scale=0.1)
    opt = adamw_with_schedule(net, cfg, total_steps=10)["optimizer"]
    backbone = {id(p) for p in net.backbone.parameters()}
    seen = 0
    for group in opt.param_groups:
        ids = {id(p) for p in group["params"]}
        assert ids <= backbone or not ids & backbone, "a group mixes backbone and decoder parameters"
        assert group["lr"] == pytest.approx(1e-4 if ids <= backbone else 1e-3)
        seen += len(ids)
    assert seen == sum(1 for _ in net.parameters())
    with pytest.raises(ValueError, match="backbone_lr_scale"):
        OptimConfig(backbone_lr_scale=0.0)


def test_fit_shows_none_of_the_lightning_notices_the_zoo_answers(tmp_path, recwarn):
    # the zoo moves its batches itself and reports clips and views a second, not FLOPs: no notice about either
    fit(tmp_path, "--trainer.max_steps", "1")
    messages = [str(w.message) for w in recwarn]
    assert not [m for m in messages if "transfer_batch_to_device" in m or "flops_per_batch" in m], messages


def test_a_size_given_to_the_data_is_refused_with_what_to_set(tmp_path, capsys):
    assert main(["fit", "--config", TINY, "--data", SMOKE_DATA, "--data.init_args.image_size", "[32, 48]",
                 "--trainer.default_root_dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "data.init_args.image_size is set ([32, 48])" in err and "model.init_args.overrides.image_size" in err
    assert not (tmp_path / "checkpoints").exists()


def test_init_from_a_weight_with_overrides_changes_only_what_the_recipe_states():
    """Fine-tuning the bundled epfv2-mnv4s.synth onto a 3-camera headset: the recipe names its architecture and the
    new view count; the weight's own deviations from the registered epfv2-mnv4s (input size, token level, window,
    head) come with it, the weights carried over."""
    from epfv2_zoo.hub import get_record, load
    from epfv2_zoo.train.supervised import EPFv2Supervised

    start = load("epfv2-mnv4s.synth")
    system = EPFv2Supervised(arch="epfv2-mnv4s", init_from="epfv2-mnv4s.synth", overrides={"num_views": 3})
    cfg = system.model.cfg
    assert cfg.num_views == 3 and tuple(cfg.image_size) == get_record("epfv2-mnv4s.synth").input.image_size
    assert cfg.heads.refine == "kpt" and cfg.decoder.window == 8
    key = "query.encoder.layers.0.weight"
    assert torch.equal(system.model.state_dict()[key], start.state_dict()[key])
    with pytest.raises(ValueError, match="holds architecture 'epfv2-mnv4s', but arch is 'epfv2-r18'"):
        EPFv2Supervised(arch="epfv2-r18", init_from="epfv2-mnv4s.synth")
