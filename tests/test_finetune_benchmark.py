"""benchmarks/finetune_headset_b.py end to end on micro data: zero-shot, fine-tuned and from-scratch runs over two
seeds through the real CLI, a table of mean ± std, and the JSON record."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from epfv2_zoo.recipes import RECIPES_DIR

REPO = Path(__file__).resolve().parents[1]


def test_table_gives_mean_and_sample_std(benchmark_script):
    bench = benchmark_script("finetune_headset_b")
    runs = [{k: 1.0 for k in bench.KEYS}, {k: 3.0 for k in bench.KEYS}]
    text = bench.table({"a": runs, "b": runs[:1]})
    assert "| a | 2 | 2.00 ± 1.41 |" in text and "| b | 1 | 1.00 |" in text


def test_micro_finetune_benchmark(tmp_path, benchmark_script):
    from epfv2_zoo.data.synthetic import default_rig
    from epfv2_zoo.hub import publish_model
    from epfv2_zoo.models.registry import create_model

    base = publish_model(create_model("epfv2-small"), default_rig((64, 96)),
                         tmp_path / "base", "test-base", training_data="random weights (test)").path
    out = tmp_path / "results.json"
    benchmark_script("finetune_headset_b").main(["--init-from", str(base), "--steps", "2", "--seeds", "0", "1", "--scratch-lr", "0.002",
                       "--recipe", str(RECIPES_DIR / "synthetic_finetune_headset_b_small.yaml"),
                       "--root", str(tmp_path / "r"), "--out", str(out), "--set",
                       "--data", str(REPO / "tests" / "fixtures" / "smoke_data.yaml"),
                       "--data.init_args.train_split", "headset_b_train", "--data.init_args.val_split",
                       "headset_b_test", "--data.init_args.test_split", "headset_b_test",
                       "--model.init_args.freeze_backbone", "true"])
    record = json.loads(out.read_text())
    assert record["seeds"] == [0, 1] and record["steps"] == 2 and record["scratch_lr"] == 0.002
    assert [len(v) for v in record["runs"].values()] == [1, 2, 2]
    ft = record["runs"]["fine-tuned (2 steps)"]
    assert ft[0] != ft[1]  # the seed changes the run
    for runs in record["runs"].values():
        for r in runs:
            assert all(v == v and 0 < v < 1e4 for v in r.values())  # finite cm values
    assert "± " in record["table"] and (tmp_path / "r" / "seed1" / "scratch" / "checkpoints" / "last.ckpt").exists()
    import torch

    def lr(kind: str, seed: int) -> float:
        ckpt = torch.load(tmp_path / "r" / f"seed{seed}" / kind / "checkpoints" / "last.ckpt", map_location="cpu",
                          weights_only=False)
        assert ckpt["global_step"] == 2  # --steps wins over the recipe's max_steps
        assert ckpt["hyper_parameters"]["freeze_backbone"] == (kind == "ft")  # scratch always trains its backbone
        return ckpt["hyper_parameters"]["optim"]["lr"]

    recipe_lr = yaml.safe_load((RECIPES_DIR / "synthetic_finetune_headset_b_small.yaml").read_text())[
        "model"]["init_args"]["optim"]["lr"]
    assert lr("scratch", 1) == 0.002 and lr("ft", 1) == recipe_lr != 0.002  # --scratch-lr reaches only scratch runs
