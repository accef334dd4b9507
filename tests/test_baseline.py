"""The mean-pose baseline: the mean of the valid training labels, scored like a model, and its recipe command."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from epfv2_zoo.recipes import RECIPES_DIR
from epfv2_zoo.body import EGOBODY3M_SKELETON
from epfv2_zoo.evaluation.baselines import mean_pose_metrics, mean_training_pose

REPO = Path(__file__).resolve().parents[1]
J = EGOBODY3M_SKELETON.num_joints


def _clip(joints, joint_valid=None, frame_valid=None):
    return SimpleNamespace(joints_headset=joints, joint_valid=joint_valid, frame_valid=frame_valid)


def test_mean_training_pose_uses_only_valid_labels():
    a = torch.zeros(2, J, 3)
    b = torch.ones(2, J, 3)
    bad = torch.full((1, J, 3), float("nan"))
    jv = torch.ones(1, J, dtype=torch.bool)
    mean = mean_training_pose([_clip(a), _clip(b), _clip(bad, joint_valid=~jv), _clip(bad, jv, torch.tensor([False]))])
    assert torch.allclose(mean, torch.full((J, 3), 0.5))
    with pytest.raises(ValueError, match="no valid label"):
        mean_training_pose([_clip(bad, joint_valid=~jv)])


def test_mean_pose_metrics_equal_the_hand_computed_error():
    g = torch.Generator().manual_seed(0)
    train = [_clip(torch.randn(4, J, 3, generator=g)) for _ in range(3)]
    test = [_clip(torch.randn(4, J, 3, generator=g)) for _ in range(2)]
    mean = torch.cat([c.joints_headset for c in train]).mean(0)
    expected = torch.cat([(c.joints_headset - mean).norm(dim=-1) for c in test]).mean() * 100
    values = mean_pose_metrics(train, test, EGOBODY3M_SKELETON, units="cm")
    assert values["mpjpe"] == pytest.approx(float(expected), rel=1e-5)
    speed = torch.cat([(c.joints_headset[1:] - c.joints_headset[:-1]).norm(dim=-1) for c in test]).mean() * 100
    assert values["mpjve"] == pytest.approx(float(speed), rel=1e-5)  # a static prediction: MPJVE = the GT speed
    assert {"mpjpe/wrists", "mpjpe/legs"} <= set(values)


def test_mean_pose_command_on_a_recipe(capsys, benchmark_script):
    module = benchmark_script("mean_pose")
    values = module.main(["--config", str(RECIPES_DIR / "synthetic_tiny.yaml"), "--data",
                          str(REPO / "tests" / "fixtures" / "smoke_data.yaml")])
    assert 0 < values["mpjpe"] < 200 and "mean-pose baseline on the test split (cm)" in capsys.readouterr().out


def test_learning_curve_prints_the_baseline_and_each_validation(capsys, benchmark_script):
    module = benchmark_script("learning_curve")
    module.main(["epfv2-tiny", "--steps", "2", "--every", "1", "--train-sequences", "1", "--set", "num_views=4"])
    out = capsys.readouterr().out
    assert "mean-pose baseline: validation MPJPE" in out
    assert "step     1: mpjpe " in out and "step     2: mpjpe " in out


class _ImageBlind(torch.nn.Module):
    """Wraps an EPFv2 and feeds it constant images: its predictions cannot depend on the images it is given."""

    def __init__(self, model):
        super().__init__()
        self.model, self.skeleton = model, model.skeleton

    def forward(self, batch):
        import dataclasses

        return self.model(dataclasses.replace(batch, images=torch.zeros_like(batch.images)))


def test_image_probe_tells_an_image_blind_model_from_one_that_looks():
    from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
    from epfv2_zoo.models.registry import create_model
    from epfv2_zoo.evaluation.baselines import image_probe_metrics

    torch.manual_seed(0)
    cfg = SyntheticConfig(image_size=(64, 96), clip_len=4, stride=4, sequence_length=8, train_sequences=0,
                          test_sequences=2)
    test = SyntheticEgoDataset(cfg, "test")  # 4 clips from 2 sequences
    model = create_model("epfv2-tiny", num_views=4, image_size=[64, 96]).train()
    with torch.no_grad():  # the heads' last layers start at zero (the template pose for any input): wake them up
        for module in (model.proposal_head, model.refine_head):
            for p in module.parameters():
                p.add_(0.01 * torch.randn_like(p))
    rows = image_probe_metrics(model, test, batch_size=3)
    assert model.training  # restored
    assert set(rows) == {"real", "blank", "other_clip"}
    assert rows["real"]["mpjpe"] != rows["blank"]["mpjpe"] and rows["real"]["mpjpe"] != rows["other_clip"]["mpjpe"]
    blind = image_probe_metrics(_ImageBlind(model), test, batch_size=3)
    assert blind["real"] == blind["blank"] == blind["other_clip"]
    assert blind["real"]["mpjpe"] > 0
    with pytest.raises(ValueError, match="unknown image probe"):
        image_probe_metrics(model, test, modes=("noise",))


def test_image_reliance_command_on_a_recipe(capsys, benchmark_script):
    module = benchmark_script("image_reliance")
    rows = module.main(["--config", str(RECIPES_DIR / "synthetic_tiny.yaml"), "--data",
                        str(REPO / "tests" / "fixtures" / "smoke_data.yaml")])
    assert set(rows) == {"real", "blank", "other_clip", "mean training pose (no input)"}
    out = capsys.readouterr().out
    assert "| blank |" in out and "| mean training pose (no input) |" in out


def test_image_reliance_scores_a_checkpoint(tmp_path, benchmark_script):
    """--ckpt evaluates that checkpoint's network, not the recipe's fresh one."""
    from epfv2_zoo.cli import main

    recipe, data = str(RECIPES_DIR / "synthetic_tiny.yaml"), str(REPO / "tests" / "fixtures" / "smoke_data.yaml")
    assert main(["fit", "--config", recipe, "--data", data, "--trainer.max_steps", "3", "--trainer.val_check_interval", "3",
          "--trainer.limit_val_batches", "1", "--trainer.check_val_every_n_epoch", "null",
          "--trainer.default_root_dir", str(tmp_path), "--trainer.logger", "false",
          "--trainer.enable_progress_bar", "false"]) == 0
    ckpt = tmp_path / "checkpoints" / "last.ckpt"  # the recipe's RunCheckpoint (best.ckpt lies beside it)
    module = benchmark_script("image_reliance")
    fresh = module.main(["--config", recipe, "--data", data])
    trained = module.main(["--ckpt", str(ckpt), "--config", recipe, "--data", data])
    assert trained["real"]["mpjpe"] != fresh["real"]["mpjpe"]
    assert trained["mean training pose (no input)"] == fresh["mean training pose (no input)"]
